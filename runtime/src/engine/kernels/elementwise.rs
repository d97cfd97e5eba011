//! Element-wise operations and layer normalisation, in f32 with the same IEEE operations
//! as the ONNX definitions (no approximations: `tanh` and `exp` are the libm ones).

/// A unary operation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Unary {
    /// `max(x, 0)`.
    Relu,
    /// `tanh(x)`.
    Tanh,
    /// `1 / (1 + exp(-x))`.
    Sigmoid,
    /// `x` if positive else `alpha·x`.
    LeakyRelu(f32),
    /// `min(max(x, lo), hi)`.
    Clip(f32, f32),
    /// `-x`.
    Neg,
    /// `|x|`.
    Abs,
    /// `exp(x)`.
    Exp,
    /// `x` if positive else `alpha·(exp(x) − 1)`.
    Elu(f32),
    /// `ln(exp(x) + 1)`, as ONNX defines it (infinite where `exp(x)` is).
    Softplus,
}

impl Unary {
    /// Applies the operation to one value.
    #[inline]
    pub fn eval(self, x: f32) -> f32 {
        match self {
            Unary::Relu => x.max(0.0),
            Unary::Tanh => x.tanh(),
            Unary::Sigmoid => 1.0 / (1.0 + (-x).exp()),
            Unary::LeakyRelu(a) => {
                if x >= 0.0 {
                    x
                } else {
                    a * x
                }
            }
            Unary::Clip(lo, hi) => x.max(lo).min(hi),
            Unary::Neg => -x,
            Unary::Abs => x.abs(),
            Unary::Exp => x.exp(),
            Unary::Elu(a) => {
                if x > 0.0 {
                    x
                } else {
                    a * x.exp_m1()
                }
            }
            Unary::Softplus => x.exp().ln_1p(),
        }
    }
}

/// An activation fused into the end of a convolution or dense layer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Activation {
    /// Nothing.
    None,
    /// `max(x, 0)`.
    Relu,
    /// Another unary operation.
    Other(Unary),
}

impl Activation {
    /// Applies the activation in place.
    pub fn apply(self, xs: &mut [f32]) {
        match self {
            Activation::None => {}
            Activation::Relu => xs.iter_mut().for_each(|x| *x = x.max(0.0)),
            Activation::Other(u) => xs.iter_mut().for_each(|x| *x = u.eval(*x)),
        }
    }
}

/// A binary arithmetic operation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Binary {
    /// `a + b`.
    Add,
    /// `a - b`.
    Sub,
    /// `a * b`.
    Mul,
    /// `a / b`.
    Div,
}

impl Binary {
    /// Applies the operation.
    #[inline]
    pub fn eval(self, a: f32, b: f32) -> f32 {
        match self {
            Binary::Add => a + b,
            Binary::Sub => a - b,
            Binary::Mul => a * b,
            Binary::Div => a / b,
        }
    }
}

/// Strided 2-D view of a buffer region: `rows` runs of `cols` values, `stride` apart.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Grid {
    /// Runs.
    pub rows: usize,
    /// Values per run.
    pub cols: usize,
    /// Distance between run starts.
    pub stride: usize,
}

impl Grid {
    /// One contiguous run of `len` values.
    pub fn flat(len: usize) -> Grid {
        Grid {
            rows: 1,
            cols: len,
            stride: len,
        }
    }

    /// Floats spanned.
    pub fn span(&self) -> usize {
        if self.rows == 0 {
            0
        } else {
            (self.rows - 1) * self.stride + self.cols
        }
    }
}

/// `dst = op(src)` over `grid` (`src` and `dst` may be the same buffer via [`unary_in_place`]).
pub fn unary(op: Unary, grid: Grid, src: &[f32], dst: &mut [f32]) {
    for r in 0..grid.rows {
        let s = &src[r * grid.stride..][..grid.cols];
        let d = &mut dst[r * grid.stride..][..grid.cols];
        for (d, &s) in d.iter_mut().zip(s) {
            *d = op.eval(s);
        }
    }
}

/// `buf = op(buf)` over `grid`.
pub fn unary_in_place(op: Unary, grid: Grid, buf: &mut [f32]) {
    for r in 0..grid.rows {
        for x in &mut buf[r * grid.stride..][..grid.cols] {
            *x = op.eval(*x);
        }
    }
}

/// How a constant operand lines up with a [`Grid`].
#[derive(Debug, Clone, PartialEq)]
pub enum ConstOperand {
    /// One value for every element.
    Scalar(f32),
    /// `cols` values, the same for every row.
    PerCol(Vec<f32>),
    /// `rows · cols` values, one per element.
    Full(Vec<f32>),
}

impl ConstOperand {
    #[inline]
    fn at(&self, r: usize, c: usize, cols: usize) -> f32 {
        match self {
            ConstOperand::Scalar(v) => *v,
            ConstOperand::PerCol(v) => v[c],
            ConstOperand::Full(v) => v[r * cols + c],
        }
    }
}

/// `x = op(x, k)` (or `op(k, x)` when `const_left`) over `grid`, in place.
pub fn binary_const_in_place(
    op: Binary,
    k: &ConstOperand,
    const_left: bool,
    grid: Grid,
    buf: &mut [f32],
) {
    for r in 0..grid.rows {
        for (c, x) in buf[r * grid.stride..][..grid.cols].iter_mut().enumerate() {
            let kv = k.at(r, c, grid.cols);
            *x = if const_left {
                op.eval(kv, *x)
            } else {
                op.eval(*x, kv)
            };
        }
    }
}

/// `dst = op(src, k)` (or `op(k, src)` when `const_left`) over `grid`.
pub fn binary_const(
    op: Binary,
    k: &ConstOperand,
    const_left: bool,
    grid: Grid,
    src: &[f32],
    dst: &mut [f32],
) {
    for r in 0..grid.rows {
        let s = &src[r * grid.stride..][..grid.cols];
        let d = &mut dst[r * grid.stride..][..grid.cols];
        for (c, (d, &x)) in d.iter_mut().zip(s).enumerate() {
            let kv = k.at(r, c, grid.cols);
            *d = if const_left {
                op.eval(kv, x)
            } else {
                op.eval(x, kv)
            };
        }
    }
}

/// `dst = op(a, b)`, element by element, all contiguous.
pub fn binary(op: Binary, a: &[f32], b: &[f32], dst: &mut [f32]) {
    for ((d, &a), &b) in dst.iter_mut().zip(a).zip(b) {
        *d = op.eval(a, b);
    }
}

/// Layer normalisation of each of `rows` contiguous rows of `cols` values:
/// `(x − mean) / sqrt(var + eps) · gamma + beta` (ONNX LayerNormalization, axis −1).
pub fn layer_norm(
    rows: usize,
    cols: usize,
    eps: f32,
    gamma: Option<&[f32]>,
    beta: Option<&[f32]>,
    src: &[f32],
    dst: &mut [f32],
) {
    for r in 0..rows {
        let x = &src[r * cols..][..cols];
        let y = &mut dst[r * cols..][..cols];
        let mean = x.iter().sum::<f32>() / cols as f32;
        let var = x.iter().map(|v| (v - mean) * (v - mean)).sum::<f32>() / cols as f32;
        let inv = 1.0 / (var + eps).sqrt();
        for (i, (y, &x)) in y.iter_mut().zip(x).enumerate() {
            let mut v = (x - mean) * inv;
            if let Some(g) = gamma {
                v *= g[i];
            }
            if let Some(b) = beta {
                v += b[i];
            }
            *y = v;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unary_ops_follow_their_definitions() {
        assert_eq!(Unary::Relu.eval(-2.0), 0.0);
        assert_eq!(Unary::LeakyRelu(0.1).eval(-2.0), -0.2);
        assert_eq!(Unary::Elu(2.0).eval(3.0), 3.0);
        assert!((Unary::Elu(2.0).eval(-1.0) - 2.0 * ((-1.0f32).exp() - 1.0)).abs() < 1e-7);
        assert!((Unary::Softplus.eval(0.0) - 2.0f32.ln()).abs() < 1e-7);
        assert_eq!(Unary::Softplus.eval(100.0), f32::INFINITY);
        assert_eq!(Unary::Clip(-1.0, 1.0).eval(3.0), 1.0);
        assert!((Unary::Sigmoid.eval(0.0) - 0.5).abs() < 1e-7);
        assert!((Unary::Tanh.eval(0.5) - 0.5f32.tanh()).abs() == 0.0);
    }

    #[test]
    fn strided_grid_skips_the_gaps() {
        let mut buf = vec![-1.0f32; 8];
        let g = Grid {
            rows: 2,
            cols: 3,
            stride: 4,
        };
        unary_in_place(Unary::Relu, g, &mut buf);
        assert_eq!(buf, vec![0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0]);
        binary_const_in_place(
            Binary::Sub,
            &ConstOperand::PerCol(vec![1.0, 2.0, 3.0]),
            true,
            g,
            &mut buf,
        );
        assert_eq!(buf, vec![1.0, 2.0, 3.0, -1.0, 1.0, 2.0, 3.0, -1.0]);
        assert_eq!(g.span(), 7);
    }

    #[test]
    fn layer_norm_normalises_each_row() {
        let src = [1.0f32, 2.0, 3.0, 4.0, 10.0, 10.0, 10.0, 10.0];
        let mut dst = [0.0f32; 8];
        layer_norm(2, 4, 1e-5, Some(&[2.0; 4]), Some(&[1.0; 4]), &src, &mut dst);
        let mean: f32 = dst[..4].iter().sum::<f32>() / 4.0;
        assert!((mean - 1.0).abs() < 1e-6);
        assert!(dst[4..].iter().all(|&v| (v - 1.0).abs() < 1e-6));
        let sd = 1.25f32.sqrt();
        assert!(
            (dst[0] - (1.0 + 2.0 * (-1.5 / (1.25f32 + 1e-5).sqrt()))).abs() < 1e-6,
            "{sd}"
        );
    }
}
