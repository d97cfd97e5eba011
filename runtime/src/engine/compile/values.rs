//! What the compiler knows about each ONNX value: a constant, the raw uint8 input, a
//! function of it not yet materialised (a lookup table), a buffer in some layout, or only a
//! shape.

use super::super::buffers::BufId;
use std::sync::Arc;

/// A constant: dims and values (as f32 and, for shape inputs, i64).
#[derive(Debug, Clone)]
pub(super) struct Const {
    pub dims: Vec<usize>,
    pub f32s: Arc<Vec<f32>>,
    pub i64s: Option<Arc<Vec<i64>>>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Layout {
    /// Row-major in the logical shape.
    Plain,
    /// Logical `[1, c, h, w]`, stored `[h][w][cs]`.
    Hwc { cs: usize },
    /// Logical `[1, c·h·w]` (a flattened `Hwc`), stored `[h][w][cs]`.
    FlatHwc {
        c: usize,
        cs: usize,
        h: usize,
        w: usize,
    },
}

#[derive(Debug, Clone)]
pub(super) enum Val {
    Const(Const),
    /// The raw uint8 observation.
    InputU8 {
        dims: Vec<usize>,
    },
    /// A function of the uint8 observation, not yet materialised.
    Lut {
        dims: Vec<usize>,
        lut: Box<[f32; 256]>,
    },
    Buf {
        buf: BufId,
        dims: Vec<usize>,
        layout: Layout,
    },
    /// A value the output needs only the shape of (it feeds nothing but `Shape`/`Size`):
    /// its dims are known, nothing computes it.
    ShapeOnly {
        dims: Vec<usize>,
    },
}

/// Elements of `dims`, saturating: a product that overflows is `usize::MAX`, which every
/// size limit refuses (a wrapped product could pass for a small one).
pub(super) fn numel(dims: &[usize]) -> usize {
    crate::limits::checked_numel(dims).unwrap_or(usize::MAX)
}
