//! Operators that change what a value is called or how it is shaped, not its values:
//! Identity, Cast, Flatten, Reshape, Squeeze, Unsqueeze, Expand to the shape a value already
//! has, and Transpose between channels-last and channels-first images.

use super::super::program::Step;
use super::attrs::{attr_i, attr_ints, input, optional_input};
use super::values::{numel, Layout, Val};
use super::{unsupported, Compiler, Unsupported, R};
use tract_onnx::pb;

pub(super) fn identity(c: &mut Compiler, n: &pb::NodeProto, out: &str) -> R<()> {
    c.alias(input(n, 0)?, out, None)
}

/// `Cast` to float: of the uint8 input it starts a lookup table; of a float it is a rename.
pub(super) fn cast(c: &mut Compiler, n: &pb::NodeProto, out: &str) -> R<()> {
    let to = attr_i(n, "to").unwrap_or(0);
    if to != pb::tensor_proto::DataType::Float as i64 {
        return unsupported(format!("Cast to type {to} (only to float)"));
    }
    match c.val(input(n, 0)?)?.clone() {
        Val::InputU8 { dims } => {
            let lut = Box::new(std::array::from_fn(|b| b as f32));
            c.set(out, Val::Lut { dims, lut });
            Ok(())
        }
        Val::Buf { .. } => c.alias(input(n, 0)?, out, None),
        _ => unsupported("Cast of a constant"),
    }
}

pub(super) fn flatten(c: &mut Compiler, n: &pb::NodeProto, out: &str) -> R<()> {
    let dims = c.dims(input(n, 0)?)?;
    let rank = dims.len() as i64;
    let mut axis = attr_i(n, "axis").unwrap_or(1);
    if axis < 0 {
        axis += rank;
    }
    if !(0..=rank).contains(&axis) {
        return unsupported(format!("Flatten axis {axis}"));
    }
    let a = axis as usize;
    let new = vec![numel(&dims[..a]), numel(&dims[a..])];
    c.reshape_to(n, out, new)
}

pub(super) fn reshape(c: &mut Compiler, n: &pb::NodeProto, out: &str) -> R<()> {
    let dims = c.dims(input(n, 0)?)?;
    let Some(shape) = c.konst(input(n, 1)?)?.and_then(|k| k.i64s) else {
        return unsupported("Reshape to a computed shape");
    };
    let allow_zero = attr_i(n, "allowzero").unwrap_or(0) != 0;
    let new = resolve_reshape(&dims, &shape, allow_zero)?;
    c.reshape_to(n, out, new)
}

/// `Expand` of a computed tensor to a shape it already has (what a broadcast of equal shapes
/// exports as): a rename. Expanding a computed tensor to a larger shape is not compiled.
pub(super) fn expand(c: &mut Compiler, n: &pb::NodeProto, out: &str) -> R<()> {
    let src = input(n, 0)?;
    let dims = c.dims(src)?;
    let Some(shape) = c.konst(input(n, 1)?)?.and_then(|k| k.i64s) else {
        return unsupported("Expand to a computed shape");
    };
    // Expand broadcasts both ways: a 1 in the shape keeps the input's dimension, and a
    // shape of higher rank than the input would add dimensions.
    let offset = dims.len().checked_sub(shape.len());
    let same = offset.is_some_and(|off| {
        shape
            .iter()
            .zip(&dims[off..])
            .all(|(&s, &d)| s == 1 || s == d as i64)
    });
    if !same {
        return unsupported(format!(
            "Expand of a computed {dims:?} to {shape:?} (only to the shape it has)"
        ));
    }
    c.alias(src, out, None)
}

/// `Transpose`. JAX/Flax and TensorFlow keep images channels-last (NHWC) and their exporters
/// wrap each run of ONNX's channels-first convolutions in `Transpose(0,3,1,2)` …
/// `Transpose(0,2,3,1)`. Channels-last is the layout the native convolutions keep anyway, so
/// into NCHW is a change of the value's layout (no step), and back to NHWC is a rename when
/// the channels fill their stride (else one compaction step). A transpose that keeps every
/// dimension above 1 in order is a reshape. Other transposes of computed values are not
/// compiled (constants are folded).
pub(super) fn transpose(c: &mut Compiler, n: &pb::NodeProto, out: &str) -> R<()> {
    let src = input(n, 0)?;
    let dims = c.dims(src)?;
    let rank = dims.len();
    let perm = match attr_ints(n, "perm") {
        Some(p) => p,
        None => (0..rank as i64).rev().collect(),
    };
    let perm = super::fold::permutation(&perm, rank)?;
    let new: Vec<usize> = perm.iter().map(|&p| dims[p]).collect();
    let kept_order = {
        let big: Vec<usize> = perm.iter().copied().filter(|&p| dims[p] != 1).collect();
        big.windows(2).all(|w| w[0] < w[1])
    };
    if kept_order {
        return c.reshape_to(n, out, new);
    }
    let layout = match c.val(src)? {
        Val::Buf { layout, .. } => Some(*layout),
        Val::Lut { .. } => Some(Layout::Plain),
        _ => None,
    };
    match (perm.as_slice(), layout) {
        // NHWC → NCHW: the same memory read as channels-last.
        ([0, 3, 1, 2], Some(Layout::Plain)) if dims[0] == 1 => {
            c.plain(src)?;
            c.alias(src, out, Some(new))?;
            c.set_layout(out, Layout::Hwc { cs: dims[3] });
            Ok(())
        }
        // Channels-last NCHW → NHWC: plain memory once the channels are contiguous.
        ([0, 2, 3, 1], Some(Layout::Hwc { cs })) => {
            let (ch, h, w) = (dims[1], dims[2], dims[3]);
            if cs == ch {
                c.alias(src, out, Some(new))?;
                c.set_layout(out, Layout::Plain);
                return Ok(());
            }
            let Val::Buf { buf, .. } = c.val(src)?.clone() else {
                return unsupported("Transpose of a value that is not a buffer");
            };
            let len = h * w * ch;
            let dst = c.planner.take(len);
            // A copy without padding is the compaction [h][w][cs] → [h][w][ch].
            c.push(Step::Pad {
                src: buf,
                dst,
                chw: (ch, h, w),
                strides: (1, w * cs, cs),
                top_left: (0, 0),
                padded_w: w,
                len,
            });
            c.set(
                out,
                Val::Buf {
                    buf: dst,
                    dims: new,
                    layout: Layout::Plain,
                },
            );
            Ok(())
        }
        _ => unsupported(format!(
            "Transpose {perm:?} of a computed {dims:?} (only between NHWC and NCHW images)"
        )),
    }
}

/// Squeeze and Unsqueeze, with their axes as an attribute (opset < 13) or a constant input.
pub(super) fn squeeze_or_unsqueeze(c: &mut Compiler, n: &pb::NodeProto, out: &str) -> R<()> {
    let dims = c.dims(input(n, 0)?)?;
    let axes: Vec<i64> = match optional_input(n, 1) {
        Some(name) => match c.konst(name)?.and_then(|k| k.i64s) {
            Some(a) => a.to_vec(),
            None => return unsupported("computed axes"),
        },
        None => attr_ints(n, "axes").unwrap_or_default(),
    };
    let new = if n.op_type == "Squeeze" {
        squeeze(&dims, &axes)?
    } else {
        unsqueeze(&dims, &axes)?
    };
    c.reshape_to(n, out, new)
}

impl Compiler {
    /// `out` is `n`'s first input reshaped to `new`; a channels-last image flattened to
    /// `[1, C·H·W]` keeps its memory order (the dense layer that reads it permutes its weights).
    /// Sets the layout of buffer value `name` (after an alias that changed what it is).
    fn set_layout(&mut self, name: &str, layout: Layout) {
        if let Some(Val::Buf { layout: l, .. }) = self.vals.get_mut(name) {
            *l = layout;
        }
    }

    fn reshape_to(&mut self, n: &pb::NodeProto, out: &str, new: Vec<usize>) -> R<()> {
        let src = input(n, 0)?;
        let dims = self.dims(src)?;
        if numel(&dims) != numel(&new) {
            return unsupported(format!("reshape {dims:?} to {new:?}"));
        }
        if let Val::Buf {
            layout: Layout::Hwc { cs },
            ..
        } = self.val(src)?.clone()
        {
            if new.len() == 2 && new[0] == 1 {
                self.alias(src, out, Some(new))?;
                let layout = Layout::FlatHwc {
                    c: dims[1],
                    cs,
                    h: dims[2],
                    w: dims[3],
                };
                if let Some(Val::Buf { layout: l, .. }) = self.vals.get_mut(out) {
                    *l = layout;
                }
                return Ok(());
            }
        }
        if let Val::Buf {
            layout: Layout::Hwc { .. } | Layout::FlatHwc { .. },
            ..
        } = self.val(src)?
        {
            if new == dims {
                return self.alias(src, out, None);
            }
            self.plain(src)?;
        }
        self.alias(src, out, Some(new))
    }
}

fn resolve_reshape(dims: &[usize], shape: &[i64], allow_zero: bool) -> R<Vec<usize>> {
    let mut out = Vec::with_capacity(shape.len());
    let mut infer = None;
    for (i, &s) in shape.iter().enumerate() {
        match s {
            -1 if infer.is_none() => {
                infer = Some(i);
                out.push(1);
            }
            0 if !allow_zero => match dims.get(i) {
                Some(&d) => out.push(d),
                None => return unsupported("Reshape 0 beyond the input rank"),
            },
            s if s > 0 => out.push(s as usize),
            s => return unsupported(format!("Reshape dimension {s}")),
        }
    }
    if let Some(i) = infer {
        let known = numel(&out);
        if known == 0 || !numel(dims).is_multiple_of(known) {
            return unsupported("Reshape -1 does not divide");
        }
        out[i] = numel(dims) / known;
    }
    Ok(out)
}

fn norm_axes(axes: &[i64], rank: usize) -> R<Vec<usize>> {
    axes.iter()
        .map(|&a| {
            let a = if a < 0 { a + rank as i64 } else { a };
            if (0..rank as i64).contains(&a) {
                Ok(a as usize)
            } else {
                unsupported(format!("axis {a}"))
            }
        })
        .collect()
}

fn squeeze(dims: &[usize], axes: &[i64]) -> R<Vec<usize>> {
    if axes.is_empty() {
        return Ok(dims.iter().copied().filter(|&d| d != 1).collect());
    }
    let axes = norm_axes(axes, dims.len())?;
    Ok(dims
        .iter()
        .enumerate()
        .filter(|(i, _)| !axes.contains(i))
        .map(|(_, &d)| d)
        .collect())
}

fn unsqueeze(dims: &[usize], axes: &[i64]) -> R<Vec<usize>> {
    let rank = dims.len() + axes.len();
    let axes = norm_axes(axes, rank)?;
    let mut it = dims.iter();
    (0..rank)
        .map(|i| {
            if axes.contains(&i) {
                Ok(1)
            } else {
                it.next().copied().ok_or(Unsupported("axes".into()))
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reshape_resolution() {
        assert_eq!(
            resolve_reshape(&[1, 32, 35, 35], &[1, -1], false).unwrap(),
            vec![1, 39200]
        );
        assert_eq!(
            resolve_reshape(&[1, 32, 35, 35], &[0, -1], false).unwrap(),
            vec![1, 39200]
        );
        assert!(resolve_reshape(&[1, 6], &[-1, -1], false).is_err());
        assert_eq!(squeeze(&[1, 6, 1], &[2]).unwrap(), vec![1, 6]);
        assert_eq!(unsqueeze(&[6], &[0]).unwrap(), vec![1, 6]);
    }
}
