//! Element-wise operators: activations and arithmetic, with the constant on either side.

use super::super::kernels::elementwise::{Binary, ConstOperand, Unary};
use super::super::kernels::Activation;
use super::super::program::Step;
use super::attrs::{attr_f, input, optional_input};
use super::values::{numel, Const, Layout, Val};
use super::{unsupported, Compiler, R};
use tract_onnx::pb;

pub(super) fn leaky_relu(c: &mut Compiler, n: &pb::NodeProto, out: &str) -> R<()> {
    let alpha = attr_f(n, "alpha").unwrap_or(0.01);
    c.unary(n, out, Unary::LeakyRelu(alpha))
}

pub(super) fn elu(c: &mut Compiler, n: &pb::NodeProto, out: &str) -> R<()> {
    let alpha = attr_f(n, "alpha").unwrap_or(1.0);
    c.unary(n, out, Unary::Elu(alpha))
}

/// `Clip` with its bounds as attributes (opset < 11) or as scalar constant inputs.
pub(super) fn clip(c: &mut Compiler, n: &pb::NodeProto, out: &str) -> R<()> {
    let mut lo = attr_f(n, "min").unwrap_or(f32::NEG_INFINITY);
    let mut hi = attr_f(n, "max").unwrap_or(f32::INFINITY);
    for (i, slot) in [(1usize, &mut lo), (2, &mut hi)] {
        if let Some(name) = optional_input(n, i) {
            match c.konst(name)? {
                Some(k) if k.f32s.len() == 1 => *slot = k.f32s[0],
                _ => return unsupported("Clip bounds must be scalar constants"),
            }
        }
    }
    c.unary(n, out, Unary::Clip(lo, hi))
}

impl Compiler {
    /// A unary operation: folded into a lookup table of the uint8 input, fused into the
    /// convolution or dense layer that wrote its input, or a step (in place when it can).
    pub(super) fn unary(&mut self, n: &pb::NodeProto, out: &str, op: Unary) -> R<()> {
        let src = input(n, 0)?;
        let v = self.val(src)?.clone();
        match v {
            Val::Lut { dims, lut } => {
                let lut = Box::new(std::array::from_fn(|b| op.eval(lut[b])));
                self.set(out, Val::Lut { dims, lut });
                Ok(())
            }
            Val::Buf { buf, dims, layout } => {
                if self.fusable.as_deref() == Some(src) && self.is_last_use(src) {
                    let act = if op == Unary::Relu {
                        Activation::Relu
                    } else {
                        Activation::Other(op)
                    };
                    let fused = match self.steps.last_mut() {
                        Some(Step::Conv { conv, .. }) if conv.act == Activation::None => {
                            conv.act = act;
                            true
                        }
                        Some(Step::Dense { dense, .. }) if dense.act == Activation::None => {
                            dense.act = act;
                            true
                        }
                        _ => false,
                    };
                    if fused {
                        self.planner.retain(buf);
                        self.set(out, Val::Buf { buf, dims, layout });
                        self.fusable = Some(out.to_string());
                        return Ok(());
                    }
                }
                let (_, grid) = self.grid_of(src)?;
                let dst = if self.is_last_use(src) {
                    self.planner.retain(buf);
                    buf
                } else {
                    self.planner.take(grid.span())
                };
                self.push(Step::Unary {
                    src: buf,
                    dst,
                    grid,
                    op,
                });
                self.set(
                    out,
                    Val::Buf {
                        buf: dst,
                        dims,
                        layout,
                    },
                );
                Ok(())
            }
            _ => unsupported("element-wise operation on a constant or raw uint8"),
        }
    }

    /// Arithmetic with a constant on either side (folded into a table, into a dense bias, or
    /// a step), or between two computed tensors of one shape.
    pub(super) fn binary(&mut self, n: &pb::NodeProto, out: &str, op: Binary) -> R<()> {
        let (a, b) = (input(n, 0)?, input(n, 1)?);
        let (ka, kb) = (self.konst(a)?, self.konst(b)?);
        let (dyn_name, k, const_left) = match (ka, kb) {
            (None, Some(k)) => (a, k, false),
            (Some(k), None) => (b, k, true),
            (None, None) => return self.binary_dynamic(a, b, out, op),
            (Some(_), Some(_)) => return unsupported("arithmetic between two constants"),
        };
        self.binary_const(dyn_name, k, const_left, out, op)
    }

    /// `out = op(x, k)` (or `op(k, x)` when `const_left`) for a constant `k` that broadcasts
    /// to the computed tensor `x`.
    pub(super) fn binary_const(
        &mut self,
        dyn_name: &str,
        k: Const,
        const_left: bool,
        out: &str,
        op: Binary,
    ) -> R<()> {
        let dims = self.dims(dyn_name)?;
        if broadcast_dims(&dims, &k.dims).as_deref() != Some(&dims[..]) {
            return unsupported(format!(
                "constant {:?} does not broadcast to {dims:?}",
                k.dims
            ));
        }
        let v = self.val(dyn_name)?.clone();
        // A scalar constant applied to a function of the uint8 input folds into its table.
        if let Val::Lut { dims, lut } = &v {
            if k.f32s.len() == 1 {
                let c = k.f32s[0];
                let lut = Box::new(std::array::from_fn(|i| {
                    if const_left {
                        op.eval(c, lut[i])
                    } else {
                        op.eval(lut[i], c)
                    }
                }));
                self.set(
                    out,
                    Val::Lut {
                        dims: dims.clone(),
                        lut,
                    },
                );
                return Ok(());
            }
            self.plain(dyn_name)?;
        }
        // A bias after a dense layer folds into its bias.
        if op == Binary::Add
            && self.fusable.as_deref() == Some(dyn_name)
            && self.is_last_use(dyn_name)
            && dims.len() == 2
            && k.f32s.len() == dims[1]
        {
            if let Some(Step::Dense { dense, .. }) = self.steps.last_mut() {
                if dense.act == Activation::None {
                    for (b, v) in dense.bias.iter_mut().zip(k.f32s.iter()) {
                        *b += v;
                    }
                    self.alias(dyn_name, out, None)?;
                    return Ok(());
                }
            }
        }
        let layout = match self.val(dyn_name)? {
            Val::Buf { layout, .. } => *layout,
            _ => return unsupported("arithmetic on a raw uint8 tensor"),
        };
        if numel(&dims) > crate::limits::MAX_TENSOR_ELEMENTS {
            return unsupported(format!(
                "a constant operand broadcast to {dims:?} is too large"
            ));
        }
        let operand = if k.f32s.len() == 1 {
            ConstOperand::Scalar(k.f32s[0])
        } else {
            match layout {
                Layout::Plain => ConstOperand::Full(expand(&k, &dims)),
                Layout::Hwc { .. } if per_channel(&k.dims, &dims) => {
                    ConstOperand::PerCol(k.f32s.to_vec())
                }
                _ => {
                    self.plain(dyn_name)?;
                    ConstOperand::Full(expand(&k, &dims))
                }
            }
        };
        let (src, grid) = self.grid_of(dyn_name)?;
        let dst = if self.is_last_use(dyn_name) {
            self.planner.retain(src);
            src
        } else {
            // Out of place; a channels-last destination's padding lanes are never read.
            self.planner.take(grid.span())
        };
        let layout = match self.val(dyn_name)? {
            Val::Buf { layout, .. } => *layout,
            _ => Layout::Plain,
        };
        self.push(Step::BinaryConst {
            src,
            dst,
            grid,
            op,
            k: operand,
            const_left,
        });
        self.set(
            out,
            Val::Buf {
                buf: dst,
                dims,
                layout,
            },
        );
        Ok(())
    }

    fn binary_dynamic(&mut self, a: &str, b: &str, out: &str, op: Binary) -> R<()> {
        let (da, db) = (self.dims(a)?, self.dims(b)?);
        if da != db {
            return unsupported(format!(
                "broadcasting between computed tensors {da:?} and {db:?}"
            ));
        }
        let (ba, _) = self.plain(a)?;
        let (bb, _) = self.plain(b)?;
        let len = numel(&da);
        let dst = self.planner.take(len);
        self.push(Step::Binary {
            a: ba,
            b: bb,
            dst,
            len,
            op,
        });
        self.set(
            out,
            Val::Buf {
                buf: dst,
                dims: da,
                layout: Layout::Plain,
            },
        );
        Ok(())
    }
}

/// Numpy broadcasting of `b` against `a`: the result shape, if they are compatible.
fn broadcast_dims(a: &[usize], b: &[usize]) -> Option<Vec<usize>> {
    let rank = a.len().max(b.len());
    let get = |d: &[usize], i: usize| {
        if i + d.len() >= rank {
            d[i + d.len() - rank]
        } else {
            1
        }
    };
    (0..rank)
        .map(|i| match (get(a, i), get(b, i)) {
            (x, y) if x == y => Some(x),
            (1, y) => Some(y),
            (x, 1) => Some(x),
            _ => None,
        })
        .collect()
}

/// Whether constant dims broadcast as one value per channel of `[1, C, H, W]`.
fn per_channel(k: &[usize], dims: &[usize]) -> bool {
    let mut padded = vec![1; 4usize.saturating_sub(k.len())];
    padded.extend_from_slice(k);
    padded.len() == 4 && padded[0] == 1 && padded[1] == dims[1] && padded[2] == 1 && padded[3] == 1
}

/// The constant broadcast to `dims`, row-major.
pub(super) fn expand(k: &Const, dims: &[usize]) -> Vec<f32> {
    let rank = dims.len();
    let mut kd = vec![1; rank - k.dims.len()];
    kd.extend_from_slice(&k.dims);
    let mut kstrides = vec![0; rank];
    let mut s = 1;
    for i in (0..rank).rev() {
        kstrides[i] = if kd[i] == 1 { 0 } else { s };
        s *= kd[i];
    }
    let total = numel(dims);
    let mut out = Vec::with_capacity(total);
    let mut idx = vec![0; rank];
    for _ in 0..total {
        let off: usize = idx.iter().zip(&kstrides).map(|(i, s)| i * s).sum();
        out.push(k.f32s[off]);
        for d in (0..rank).rev() {
            idx[d] += 1;
            if idx[d] < dims[d] {
                break;
            }
            idx[d] = 0;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;

    #[test]
    fn broadcasting_rules() {
        assert_eq!(
            broadcast_dims(&[1, 32, 5, 5], &[32, 1, 1]),
            Some(vec![1, 32, 5, 5])
        );
        assert_eq!(broadcast_dims(&[1, 50], &[50]), Some(vec![1, 50]));
        assert_eq!(broadcast_dims(&[1, 50], &[3]), None);
        assert!(per_channel(&[32, 1, 1], &[1, 32, 5, 5]));
        assert!(!per_channel(&[5], &[1, 32, 5, 5]));
    }

    #[test]
    fn expand_repeats_along_broadcast_axes() {
        let k = Const {
            dims: vec![2, 1],
            f32s: Arc::new(vec![1.0, 2.0]),
            i64s: None,
        };
        assert_eq!(expand(&k, &[1, 2, 3]), vec![1.0, 1.0, 1.0, 2.0, 2.0, 2.0]);
    }
}
