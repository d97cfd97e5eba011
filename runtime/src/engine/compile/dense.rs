//! Dense layers: `Gemm` and `MatMul` by a constant, onto a plain vector or a flattened
//! channels-last image (whose order the packed weights absorb).

use super::super::kernels::dense::PackedDense;
use super::super::program::Step;
use super::attrs::{attr_f, attr_i, input};
use super::values::{numel, Layout, Val};
use super::{unsupported, Compiler, R};
use tract_onnx::pb;

impl Compiler {
    /// A dense layer from `x`, whose elements (whatever its shape) are the K inputs, with
    /// logical weights `w(k, n)`, to an output of shape `out_dims` (`n_out` elements).
    pub(super) fn dense(
        &mut self,
        x: &str,
        out: &str,
        out_dims: Vec<usize>,
        w: impl Fn(usize, usize) -> f32,
        bias: Option<Vec<f32>>,
    ) -> R<()> {
        let k = numel(&self.dims(x)?);
        let n_out = numel(&out_dims);
        if matches!(
            self.val(x)?,
            Val::Lut { .. }
                | Val::Buf {
                    layout: Layout::Hwc { .. },
                    ..
                }
        ) {
            self.plain(x)?;
        }
        let (buf, k_phys, perm) = match self.val(x)? {
            Val::Buf {
                buf,
                layout: Layout::Plain,
                ..
            } => (*buf, k, (0..k).collect::<Vec<_>>()),
            Val::Buf {
                buf,
                layout: Layout::FlatHwc { c, cs, h, w },
                ..
            } => {
                // Logical k = ch·h·w + y·w + x sits at memory position (y·w + x)·cs + ch.
                let (c, cs, h, w) = (*c, *cs, *h, *w);
                let perm = (0..k)
                    .map(|kl| {
                        let (ch, px) = (kl / (h * w), kl % (h * w));
                        px * cs + ch
                    })
                    .collect();
                if cs != c {
                    // Padding channels would be read (with zero weights): a non-finite value
                    // there would poison the sum, so only exact-width layouts are permuted.
                    let (b, _) = self.plain(x)?;
                    (b, k, (0..k).collect())
                } else {
                    (*buf, h * w * cs, perm)
                }
            }
            _ => return unsupported("dense layer input"),
        };
        let dense = PackedDense::new(n_out, k_phys, &perm, w, bias);
        let dst = self.planner.take(n_out);
        self.push(Step::Dense {
            src: buf,
            dst,
            dense: Box::new(dense),
        });
        self.set(
            out,
            Val::Buf {
                buf: dst,
                dims: out_dims,
                layout: Layout::Plain,
            },
        );
        self.fusable = Some(out.to_string());
        Ok(())
    }

    pub(super) fn gemm(&mut self, n: &pb::NodeProto, out: &str) -> R<()> {
        let a = input(n, 0)?;
        let Some(b) = n.input.get(1).map(|s| self.konst(s)).transpose()?.flatten() else {
            return unsupported("Gemm B must be constant");
        };
        let trans_a = attr_i(n, "transA").unwrap_or(0) != 0;
        let trans_b = attr_i(n, "transB").unwrap_or(0) != 0;
        let alpha = attr_f(n, "alpha").unwrap_or(1.0);
        let beta = attr_f(n, "beta").unwrap_or(1.0);
        if b.dims.len() != 2 {
            return unsupported("Gemm B must be 2-D");
        }
        let (kb, nb) = if trans_b {
            (b.dims[1], b.dims[0])
        } else {
            (b.dims[0], b.dims[1])
        };
        // A batch of one: A is [1, K], or [K, 1] read transposed (the same memory).
        let dims = self.dims(a)?;
        let ka = match (trans_a, dims.as_slice()) {
            (false, [1, k]) | (true, [k, 1]) => *k,
            _ => {
                return unsupported(format!(
                    "Gemm A {dims:?} (transA {}) is not one row",
                    trans_a as u8
                ))
            }
        };
        if ka != kb {
            return unsupported(format!("Gemm A {dims:?} against B {:?}", b.dims));
        }
        let bias = match n.input.get(2).filter(|s| !s.is_empty()) {
            Some(s) => match self.konst(s)? {
                Some(c) if c.f32s.len() == nb => Some(c.f32s.iter().map(|v| beta * v).collect()),
                Some(c) if c.f32s.len() == 1 => Some(vec![beta * c.f32s[0]; nb]),
                _ => return unsupported("Gemm C must be a constant of N values or a scalar"),
            },
            None => None,
        };
        let bw = b.f32s.clone();
        let weight = move |k: usize, j: usize| {
            let v = if trans_b {
                bw[j * kb + k]
            } else {
                bw[k * nb + j]
            };
            if alpha == 1.0 {
                v
            } else {
                alpha * v
            }
        };
        self.dense(a, out, vec![1, nb], weight, bias)
    }

    pub(super) fn matmul(&mut self, n: &pb::NodeProto, out: &str) -> R<()> {
        let a = input(n, 0)?;
        let Some(b) = n.input.get(1).map(|s| self.konst(s)).transpose()?.flatten() else {
            return unsupported("MatMul right operand must be constant");
        };
        if b.dims.len() != 2 {
            return unsupported("MatMul right operand must be 2-D");
        }
        let (kb, nb) = (b.dims[0], b.dims[1]);
        // A batch of one: every dimension of A but the last is 1.
        let dims = self.dims(a)?;
        if dims.last() != Some(&kb) || numel(&dims) != kb {
            return unsupported(format!(
                "MatMul {dims:?} by {:?} (A must be one row)",
                b.dims
            ));
        }
        let mut out_dims = dims;
        *out_dims.last_mut().expect("checked above") = nb;
        let bw = b.f32s.clone();
        self.dense(a, out, out_dims, move |k, j| bw[k * nb + j], None)
    }
}
