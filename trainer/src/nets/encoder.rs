//! DrQ-v2's conv encoder: `x/255 − 0.5`, Conv 3×3 s2 (32), ReLU, 3 × (Conv 3×3 s1 (32), ReLU),
//! flattened in NCHW order (32·35·35 = 39200 for 84×84 input).

use tch::nn::Path;
use tch::{Kind, Tensor};

use super::layers::{to_channels_last, Conv3x3};
use super::native_conv::{self, ConvShape, NativeConvError};
use crate::device::Precision;

/// Conv channels.
pub const CHANNELS: i64 = 32;

/// PyTorch's `nn.Sequential` index of each conv (its variables are `convnet.{index}.*`).
const CONV_INDICES: [&str; 4] = ["0", "2", "4", "6"];

/// The encoder.
#[derive(Debug)]
pub struct Encoder {
    convs: Vec<Conv3x3>,
    /// Each conv's shape, channels-last (for the native kernels).
    shapes: Vec<ConvShape>,
    precision: Precision,
    channels_last: bool,
    native: bool,
    repr_dim: i64,
}

/// What the native forward keeps for its backward: each conv's (channels-last) input and the
/// last conv's output.
#[derive(Debug)]
pub struct EncoderTape {
    /// Each conv's input, `[B, H, W, C]` (after conv 1: the ReLU output of the conv before).
    pub(crate) inputs: Vec<Tensor>,
    /// The last conv's ReLU output, `[B, H, W, C]`.
    pub(crate) last: Tensor,
}

/// Output side of a 3×3 unpadded conv.
fn conv_out(size: i64, stride: i64) -> i64 {
    (size - 3) / stride + 1
}

/// One conv of the encoder (3×3, unpadded): its input, stride and output.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ConvLayer {
    /// Input channels.
    pub c_in: i64,
    /// Input height.
    pub height: i64,
    /// Input width.
    pub width: i64,
    /// Stride (2 for the first conv, 1 after).
    pub stride: i64,
    /// Output channels ([`CHANNELS`]).
    pub c_out: i64,
    /// Output height.
    pub out_height: i64,
    /// Output width.
    pub out_width: i64,
}

impl ConvLayer {
    /// Length of its output, flattened.
    pub fn out_len(&self) -> i64 {
        self.c_out * self.out_height * self.out_width
    }

    /// Floating-point operations (2 per multiply-add) of one forward over `batch` images.
    pub fn forward_flops(&self, batch: i64) -> f64 {
        2.0 * (batch * self.out_height * self.out_width * self.c_out * self.c_in * 9) as f64
    }
}

/// The encoder's convs, first to last, for observations of `channels × height × width`.
pub fn conv_layers(channels: i64, height: i64, width: i64) -> Vec<ConvLayer> {
    let (mut c_in, mut h, mut w) = (channels, height, width);
    (0..CONV_INDICES.len())
        .map(|i| {
            let stride = if i == 0 { 2 } else { 1 };
            let layer = ConvLayer {
                c_in,
                height: h,
                width: w,
                stride,
                c_out: CHANNELS,
                out_height: conv_out(h, stride),
                out_width: conv_out(w, stride),
            };
            (c_in, h, w) = (layer.c_out, layer.out_height, layer.out_width);
            layer
        })
        .collect()
}

impl Encoder {
    /// Registers `convnet.{0,2,4,6}.{weight,bias}` (PyTorch's `nn.Sequential` indices) for
    /// observations of `channels × height × width`. With `native`, the update's convolutions
    /// run on [`native_conv`]'s kernels (CPU; the caller checked that this CPU runs them): all
    /// of them in f32, the weight gradients in bf16 (see [`Encoder::forward_native`]).
    pub fn new(
        path: &Path,
        channels: i64,
        height: i64,
        width: i64,
        precision: Precision,
        channels_last: bool,
        native: bool,
    ) -> Self {
        let net = path / "convnet";
        let layers = conv_layers(channels, height, width);
        let mut convs = Vec::new();
        let mut shapes = Vec::new();
        for (l, index) in layers.iter().zip(CONV_INDICES) {
            convs.push(Conv3x3::new(&net, index, l.c_in, l.c_out, l.stride));
            shapes.push(ConvShape::new(
                l.c_in as usize,
                l.height as usize,
                l.width as usize,
                l.c_out as usize,
                3,
                l.stride as usize,
            ));
        }
        let last = layers.last().copied();
        Self {
            convs,
            shapes,
            precision,
            channels_last,
            native,
            repr_dim: last.map_or(0, |l| l.out_len()),
        }
    }

    /// Whether the convolutions run on the native kernels.
    pub fn is_native(&self) -> bool {
        self.native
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
    ///
    /// # Panics
    /// On a batch of another shape, as libtorch's own operators do.
    pub fn forward(&self, obs: &Tensor) -> Tensor {
        if self.native {
            return match self.forward_native(obs, false) {
                Ok((h, _)) => h,
                Err(e) => panic!("{e}"),
            };
        }
        let kind = self.precision.kind();
        let mut x = obs.to_kind(kind);
        if self.channels_last {
            x = to_channels_last(&x);
        }
        for (i, conv) in self.convs.iter().enumerate() {
            x = if i == 0 {
                let (w, b) = self.folded_first();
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

impl Encoder {
    /// Conv 1's weights and bias with the `x/255 − 0.5` normalisation folded in (see
    /// [`Encoder::forward`]).
    fn folded_first(&self) -> (Tensor, Tensor) {
        let conv = &self.convs[0];
        let w = &conv.weight / 255.0;
        let b = &conv.bias
            - conv
                .weight
                .sum_dim_intlist([1, 2, 3].as_slice(), false, Kind::Float)
                * 0.5;
        (w, b)
    }

    /// [`Encoder::forward`] outside autograd for the native backward: `h` (not requiring
    /// grad) and, with `keep`, the tape that [`Encoder::backward_native`] needs. In f32 the
    /// convolutions run on the native kernels; in bf16 on libtorch's (oneDNN's bf16 forwards
    /// run near the CPU's bf16 peak), channels-last, keeping their bf16 inputs.
    pub fn forward_native(
        &self,
        obs: &Tensor,
        keep: bool,
    ) -> Result<(Tensor, Option<EncoderTape>), NativeConvError> {
        if self.precision == Precision::Bf16 {
            return self.forward_bf16_tape(obs, keep);
        }
        tch::no_grad(|| {
            // Channels-last f32: free when the sampler already laid the batch out NHWC.
            let mut x = obs.to_kind(Kind::Float).permute([0, 2, 3, 1]).contiguous();
            let mut inputs = Vec::new();
            for (i, (conv, shape)) in self.convs.iter().zip(&self.shapes).enumerate() {
                let y = if i == 0 {
                    let (w, b) = self.folded_first();
                    native_conv::forward(shape, &x, &w, &b, true)?
                } else {
                    native_conv::forward(shape, &x, &conv.weight, &conv.bias, true)?
                };
                if keep {
                    inputs.push(x);
                }
                x = y;
            }
            let batch = x.size()[0];
            // The flatten follows the logical NCHW order, as the libtorch path's does.
            let h = x.permute([0, 3, 1, 2]).reshape([batch, -1]);
            let tape = keep.then_some(EncoderTape { inputs, last: x });
            Ok((h, tape))
        })
    }

    /// The bf16 forward of [`Encoder::forward_native`]: libtorch's channels-last convolutions,
    /// whose outputs are already `[B, H, W, C]` in memory (the tape takes them as such).
    fn forward_bf16_tape(
        &self,
        obs: &Tensor,
        keep: bool,
    ) -> Result<(Tensor, Option<EncoderTape>), NativeConvError> {
        tch::no_grad(|| {
            let kind = Kind::BFloat16;
            let mut x = to_channels_last(&obs.to_kind(kind));
            let mut inputs = Vec::new();
            for (i, conv) in self.convs.iter().enumerate() {
                let y = if i == 0 {
                    let (w, b) = self.folded_first();
                    Conv3x3::apply(&x, &w, &b, conv.stride, kind, true)
                } else {
                    conv.forward(&x, kind, true)
                }
                .relu_();
                if keep {
                    inputs.push(nhwc(&x));
                }
                x = y;
            }
            let last = nhwc(&x);
            let h = native_conv::bf16::planar_f32(&last)?;
            let tape = keep.then_some(EncoderTape { inputs, last });
            Ok((h, tape))
        })
    }

    /// The gradients of the encoder's variables (`convnet.{i}.weight`, `convnet.{i}.bias`)
    /// given `dh`, the gradient of the loss with respect to the `h` that
    /// [`Encoder::forward_native`] returned with `tape`.
    pub fn backward_native(
        &self,
        tape: &EncoderTape,
        dh: &Tensor,
    ) -> Result<Vec<(String, Tensor)>, NativeConvError> {
        let bf16 = self.precision == Precision::Bf16;
        tch::no_grad(|| {
            // Back to channels-last, through the last ReLU.
            let dh = dh.contiguous();
            let mut dy = if bf16 {
                native_conv::bf16::relu_grad_to_channels_last(&dh, &tape.last)?
            } else {
                native_conv::relu_grad_to_channels_last(&dh, &tape.last)?
            };
            let mut grads = Vec::new();
            for i in (0..self.convs.len()).rev() {
                let (shape, x) = (&self.shapes[i], &tape.inputs[i]);
                let (mut dw, db) = if bf16 {
                    native_conv::bf16::weight_grad(shape, x, &dy)?
                } else {
                    native_conv::weight_grad(shape, x, &dy)?
                };
                if i > 0 {
                    // Through this conv to its input, then through the ReLU that made it.
                    let weight = &self.convs[i].weight;
                    dy = if bf16 {
                        bf16_input_grad(&dy, weight, x)
                    } else {
                        native_conv::input_grad(shape, &dy, weight, Some(x))?
                    };
                } else {
                    // Conv 1 ran with W/255 and b − ½ΣW: dL/dW = dL/dW'/255 − ½ dL/db'.
                    dw = dw / 255.0 - db.view([-1, 1, 1, 1]) * 0.5;
                }
                let index = CONV_INDICES[i];
                grads.push((format!("convnet.{index}.weight"), dw));
                grads.push((format!("convnet.{index}.bias"), db));
            }
            Ok(grads)
        })
    }
}

/// `[B, C, H, W]` stored channels-last, as the contiguous `[B, H, W, C]` it is in memory (a
/// view; a copy only if it was not channels-last).
fn nhwc(x: &Tensor) -> Tensor {
    x.permute([0, 2, 3, 1]).contiguous()
}

/// The bf16 gradient of a stride-1 conv's input (`[B, H, W, C]`, through the ReLU that made
/// the input `x`) from its output gradient `dy`: libtorch's transposed convolution (oneDNN's
/// backward-data kernel, as autograd runs it), channels-last.
fn bf16_input_grad(dy: &Tensor, weight: &Tensor, x: &Tensor) -> Tensor {
    let nchw = |t: &Tensor| t.permute([0, 3, 1, 2]);
    let w = to_channels_last(&weight.to_kind(Kind::BFloat16));
    let dx = nchw(dy).conv_transpose2d(&w, None::<Tensor>, [1], [0], [0], 1, [1]);
    nhwc(&nchw(x).threshold_backward(&dx, 0.0))
}
