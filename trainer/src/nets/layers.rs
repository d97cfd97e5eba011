//! The few layers the agent uses, over plain tensors registered in a `VarStore` under stable
//! names (`trunk.weight`, `policy.0.weight`, ...), initialised as DrQ-v2 initialises them:
//! orthogonal weights (gain 1 for Linear, √2 for Conv), zero biases, LayerNorm at (1, 0).

use tch::nn::{Init, Path};
use tch::{Kind, Tensor};

/// ReLU's gain, √2, used for the conv layers.
pub const RELU_GAIN: f64 = std::f64::consts::SQRT_2;

/// `y = x Wᵀ + b`, weight `[out, in]` as in PyTorch.
#[derive(Debug)]
pub struct Linear {
    /// `[out, in]`.
    pub weight: Tensor,
    /// `[out]`.
    pub bias: Tensor,
}

impl Linear {
    /// Registers `name.weight` and `name.bias` under `path`.
    pub fn new(path: &Path, name: &str, inputs: i64, outputs: i64) -> Self {
        let p = path / name;
        Self {
            weight: p.var("weight", &[outputs, inputs], Init::Orthogonal { gain: 1.0 }),
            bias: p.var("bias", &[outputs], Init::Const(0.0)),
        }
    }

    /// Applies the layer in f32.
    pub fn forward(&self, x: &Tensor) -> Tensor {
        x.linear(&self.weight, Some(&self.bias))
    }

    /// Applies the layer computing in `kind` (input and weights cast; output in `kind`).
    pub fn forward_in(&self, x: &Tensor, kind: Kind) -> Tensor {
        if kind == Kind::Float {
            return self.forward(&x.to_kind(Kind::Float));
        }
        x.to_kind(kind)
            .linear(&self.weight.to_kind(kind), Some(&self.bias.to_kind(kind)))
    }
}

/// LayerNorm over the last dimension (eps 1e-5, as PyTorch).
#[derive(Debug)]
pub struct LayerNorm {
    /// Scale, `[dim]`.
    pub weight: Tensor,
    /// Shift, `[dim]`.
    pub bias: Tensor,
    dim: i64,
}

impl LayerNorm {
    /// Registers `name.weight` (ones) and `name.bias` (zeros).
    pub fn new(path: &Path, name: &str, dim: i64) -> Self {
        let p = path / name;
        Self {
            weight: p.var("weight", &[dim], Init::Const(1.0)),
            bias: p.var("bias", &[dim], Init::Const(0.0)),
            dim,
        }
    }

    /// Applies the layer.
    pub fn forward(&self, x: &Tensor) -> Tensor {
        x.layer_norm([self.dim], Some(&self.weight), Some(&self.bias), 1e-5, true)
    }
}

/// 3×3 convolution, no padding, weight `[out, in, 3, 3]`.
#[derive(Debug)]
pub struct Conv3x3 {
    /// `[out, in, 3, 3]`.
    pub weight: Tensor,
    /// `[out]`.
    pub bias: Tensor,
    /// Stride in both directions.
    pub stride: i64,
}

impl Conv3x3 {
    /// Registers `name.weight` (orthogonal, gain √2) and `name.bias`.
    pub fn new(path: &Path, name: &str, inputs: i64, outputs: i64, stride: i64) -> Self {
        let p = path / name;
        // tch's `var(.., Init::Orthogonal)` returns the flattened [out, in·9] matrix for a 4-D
        // shape; `Tensor::init` fills the 4-D tensor through a view instead.
        let mut weight = p.var("weight", &[outputs, inputs, 3, 3], Init::Const(0.0));
        weight.init(Init::Orthogonal { gain: RELU_GAIN });
        Self {
            weight,
            bias: p.var("bias", &[outputs], Init::Const(0.0)),
            stride,
        }
    }

    /// Applies the convolution with its weights cast to `kind` (f32 master weights; a bf16
    /// `kind` gives autocast-style mixed precision, the cast's backward returns f32 grads).
    pub fn forward(&self, x: &Tensor, kind: Kind, channels_last: bool) -> Tensor {
        Self::apply(
            x,
            &self.weight,
            &self.bias,
            self.stride,
            kind,
            channels_last,
        )
    }

    /// A 3×3 unpadded convolution of `x` with (f32) `weight` and `bias` cast to `kind`.
    pub fn apply(
        x: &Tensor,
        weight: &Tensor,
        bias: &Tensor,
        stride: i64,
        kind: Kind,
        channels_last: bool,
    ) -> Tensor {
        let mut w = weight.to_kind(kind);
        if channels_last {
            w = to_channels_last(&w);
        }
        x.conv2d(&w, Some(&bias.to_kind(kind)), [stride], [0], [1], 1)
    }
}

/// The same logical NCHW tensor stored NHWC (what PyTorch calls channels-last), so that oneDNN
/// picks its NHWC kernels.
pub fn to_channels_last(x: &Tensor) -> Tensor {
    x.permute([0, 2, 3, 1]).contiguous().permute([0, 3, 1, 2])
}

/// `K` independent Linear layers applied at once with a batched matmul (DrQ-v2's
/// `DenseParallel`): weight `[K, in, out]`, bias `[K, 1, out]`. Input `[B, in]` (shared by all
/// heads) or `[K, B, in]`; output `[K, B, out]`.
#[derive(Debug)]
pub struct ParallelLinear {
    /// `[K, in, out]`; head `k`'s weight is `weight[k]ᵀ` in PyTorch's `[out, in]` convention.
    pub weight: Tensor,
    /// `[K, 1, out]`.
    pub bias: Tensor,
}

impl ParallelLinear {
    /// Registers `name.weight` and `name.bias`; each head is orthogonal with gain 1, exactly
    /// the init of a separate `Linear(in, out)`.
    pub fn new(path: &Path, name: &str, heads: i64, inputs: i64, outputs: i64) -> Self {
        let p = path / name;
        let heads_init: Vec<Tensor> = (0..heads)
            .map(|_| {
                tch::nn::init(
                    Init::Orthogonal { gain: 1.0 },
                    &[outputs, inputs],
                    p.device(),
                )
                .tr()
            })
            .collect();
        let init = Tensor::stack(&heads_init, 0).contiguous();
        Self {
            weight: p.var_copy("weight", &init),
            bias: p.var("bias", &[heads, 1, outputs], Init::Const(0.0)),
        }
    }

    /// Applies every head, computing in `kind` (output in `kind`).
    pub fn forward_in(&self, x: &Tensor, kind: Kind) -> Tensor {
        let x = if x.dim() == 2 {
            x.unsqueeze(0)
        } else {
            x.shallow_clone()
        };
        if kind == Kind::Float {
            return x.to_kind(Kind::Float).matmul(&self.weight) + &self.bias;
        }
        x.to_kind(kind).matmul(&self.weight.to_kind(kind)) + self.bias.to_kind(kind)
    }
}
