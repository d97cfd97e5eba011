//! Normalisation: `LayerNormalization` over the last axis, and `BatchNormalization` in
//! inference form (folded into the layer before it where it can be).

use super::super::kernels::elementwise::Binary;
use super::super::kernels::Activation;
use super::super::program::Step;
use super::attrs::{attr_f, attr_i, input};
use super::values::{numel, Const, Layout, Val};
use super::{unsupported, Compiler, R};
use std::sync::Arc;
use tract_onnx::pb;

impl Compiler {
    /// `BatchNormalization` with its statistics as constants: per channel,
    /// `y = (x − mean) / sqrt(var + ε) · scale + B = a·x + b`. Folded into the convolution or
    /// dense layer that wrote `x` when nothing else reads that layer's output (an exporter's
    /// Conv → BatchNormalization), so it costs nothing at run time; otherwise two
    /// per-channel steps.
    pub(super) fn batch_norm(&mut self, n: &pb::NodeProto, out: &str) -> R<()> {
        if attr_i(n, "training_mode").unwrap_or(0) != 0 {
            return unsupported("BatchNormalization in training mode");
        }
        let x = input(n, 0)?;
        let dims = self.dims(x)?;
        if dims.len() < 2 || dims[0] != 1 {
            return unsupported(format!("BatchNormalization of {dims:?} (needs [1, C, …])"));
        }
        let channels = dims[1];
        let param = |i: usize| -> R<Arc<Vec<f32>>> {
            match self.konst(input(n, i)?)? {
                Some(k) if k.f32s.len() == channels => Ok(k.f32s),
                _ => unsupported(format!(
                    "BatchNormalization input {i} must be a constant of {channels} values"
                )),
            }
        };
        let (scale, shift, mean, var) = (param(1)?, param(2)?, param(3)?, param(4)?);
        let eps = attr_f(n, "epsilon").unwrap_or(1e-5);
        let a: Vec<f32> = (0..channels)
            .map(|i| scale[i] / (var[i] + eps).sqrt())
            .collect();
        let b: Vec<f32> = (0..channels).map(|i| shift[i] - mean[i] * a[i]).collect();

        if self.fusable.as_deref() == Some(x) && self.is_last_use(x) {
            let folded = match self.steps.last_mut() {
                Some(Step::Conv { conv, .. }) if conv.act == Activation::None => {
                    let cp = conv.geom.cout_pad;
                    for row in conv.weights.chunks_exact_mut(cp) {
                        for (w, a) in row.iter_mut().zip(&a) {
                            *w *= a;
                        }
                    }
                    for ((bias, a), b) in conv.bias.iter_mut().zip(&a).zip(&b) {
                        *bias = *bias * a + b;
                    }
                    true
                }
                Some(Step::Dense { dense, .. })
                    if dense.act == Activation::None && dense.n == channels && !dense.is_bf16() =>
                {
                    if let Some((weights, stride)) = dense.f32_rows_mut() {
                        for (row, a) in weights.chunks_exact_mut(stride).zip(&a) {
                            row.iter_mut().for_each(|w| *w *= a);
                        }
                    }
                    for ((bias, a), b) in dense.bias.iter_mut().zip(&a).zip(&b) {
                        *bias = *bias * a + b;
                    }
                    true
                }
                _ => false,
            };
            if folded {
                return self.alias(x, out, None);
            }
        }

        // One value per channel, broadcast over the dimensions after it.
        let per_channel = |values: Vec<f32>| {
            let mut k_dims = vec![channels];
            k_dims.resize(dims.len() - 1, 1);
            Const {
                dims: k_dims,
                f32s: Arc::new(values),
                i64s: None,
            }
        };
        let scaled = format!("{out}\u{1}scaled");
        self.binary_const(x, per_channel(a), false, &scaled, Binary::Mul)?;
        self.uses.insert(scaled.clone(), 1);
        self.binary_const(&scaled, per_channel(b), false, out, Binary::Add)?;
        self.drop_value(&scaled);
        Ok(())
    }

    /// `LayerNormalization` over the axes from `axis` on: with the value row-major these are
    /// contiguous rows, normalised one by one.
    pub(super) fn layer_norm(&mut self, n: &pb::NodeProto, out: &str) -> R<()> {
        let x = input(n, 0)?;
        let dims = self.dims(x)?;
        let rank = dims.len() as i64;
        let mut axis = attr_i(n, "axis").unwrap_or(-1);
        if axis < 0 {
            axis += rank;
        }
        if !(0..rank).contains(&axis) {
            return unsupported(format!(
                "LayerNormalization axis {axis} of a rank-{rank} value"
            ));
        }
        if attr_i(n, super::layer_norm_pattern::SINGLE_AXIS) == Some(1) && axis != rank - 1 {
            return unsupported(format!(
                "a layer normalisation written out over axis {axis} of a rank-{rank} value (only the last axis)"
            ));
        }
        if attr_i(n, "stash_type").unwrap_or(1) != 1 {
            return unsupported("LayerNormalization stash_type");
        }
        let cols = numel(&dims[axis as usize..]);
        let param = |i: usize| -> R<Option<Vec<f32>>> {
            match n.input.get(i).filter(|s| !s.is_empty()) {
                None => Ok(None),
                Some(s) => match self.konst(s)? {
                    Some(k) if k.f32s.len() == cols => Ok(Some(k.f32s.to_vec())),
                    _ => unsupported(
                        "LayerNormalization scale and bias must be constants of the normalised shape",
                    ),
                },
            }
        };
        let (gamma, beta) = (param(1)?, param(2)?);
        let eps = attr_f(n, "epsilon").unwrap_or(1e-5);
        let (src, _) = self.plain(x)?;
        let len = numel(&dims);
        let dst = self.planner.take(len);
        self.push(Step::LayerNorm {
            src,
            dst,
            rows: len / cols,
            cols,
            eps,
            gamma,
            beta,
        });
        self.set(
            out,
            Val::Buf {
                buf: dst,
                dims,
                layout: Layout::Plain,
            },
        );
        Ok(())
    }
}
