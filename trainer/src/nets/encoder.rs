//! DrQ-v2's conv encoder: `x/255 − 0.5`, Conv 3×3 s2 (32), ReLU, 3 × (Conv 3×3 s1 (32), ReLU),
//! flattened in NCHW order (32·35·35 = 39200 for 84×84 input).

use tch::nn::Path;
use tch::{Kind, Tensor};

use super::layers::{to_channels_last, Conv3x3};
use crate::config::Precision;

/// Conv channels.
pub const CHANNELS: i64 = 32;

/// The encoder.
#[derive(Debug)]
pub struct Encoder {
    convs: Vec<Conv3x3>,
    precision: Precision,
    channels_last: bool,
    repr_dim: i64,
}

/// Output side of a 3×3 unpadded conv.
fn conv_out(size: i64, stride: i64) -> i64 {
    (size - 3) / stride + 1
}

impl Encoder {
    /// Registers `convnet.{0,2,4,6}.{weight,bias}` (PyTorch's `nn.Sequential` indices) for
    /// observations of `channels × height × width`.
    pub fn new(
        path: &Path,
        channels: i64,
        height: i64,
        width: i64,
        precision: Precision,
        channels_last: bool,
    ) -> Self {
        let net = path / "convnet";
        let convs = vec![
            Conv3x3::new(&net, "0", channels, CHANNELS, 2),
            Conv3x3::new(&net, "2", CHANNELS, CHANNELS, 1),
            Conv3x3::new(&net, "4", CHANNELS, CHANNELS, 1),
            Conv3x3::new(&net, "6", CHANNELS, CHANNELS, 1),
        ];
        let (mut h, mut w) = (height, width);
        for c in &convs {
            h = conv_out(h, c.stride);
            w = conv_out(w, c.stride);
        }
        Self {
            convs,
            precision,
            channels_last,
            repr_dim: CHANNELS * h * w,
        }
    }

    /// Length of the flattened output.
    pub fn repr_dim(&self) -> i64 {
        self.repr_dim
    }

    /// The conv layers in order (for export).
    pub fn convs(&self) -> &[Conv3x3] {
        &self.convs
    }

    /// Encodes `[B, C, H, W]` observations (u8 or float pixel values in 0..=255) to
    /// `f32[B, repr_dim]`: conv(x/255 − 0.5), ReLU, three more conv + ReLU, flatten.
    ///
    /// The normalisation is folded into the first convolution, which is linear and unpadded:
    /// conv(x/255 − 0.5; W, b) = conv(x; W/255, b − ½ ΣW), so the input needs one cast (u8 to
    /// the compute kind, exact for 0..=255) instead of three elementwise passes. The parameters
    /// are still W and b (what checkpoints and the ONNX export hold). A batch that the sampler
    /// already laid out channels-last is used as is.
    pub fn forward(&self, obs: &Tensor) -> Tensor {
        let kind = self.precision.kind();
        let mut x = obs.to_kind(kind);
        if self.channels_last {
            x = to_channels_last(&x);
        }
        for (i, conv) in self.convs.iter().enumerate() {
            x = if i == 0 {
                let w = &conv.weight / 255.0;
                let b = &conv.bias
                    - conv
                        .weight
                        .sum_dim_intlist([1, 2, 3].as_slice(), false, Kind::Float)
                        * 0.5;
                Conv3x3::apply(&x, &w, &b, conv.stride, kind, self.channels_last)
            } else {
                conv.forward(&x, kind, self.channels_last)
            }
            .relu();
        }
        // reshape follows the logical NCHW order whatever the memory format.
        x.to_kind(Kind::Float).reshape([x.size()[0], -1])
    }
}
