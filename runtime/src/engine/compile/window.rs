//! The sliding-window geometry Conv and the pooling operators share: strides, dilations,
//! explicit or automatic padding, output size, and where the input image lives in memory.

use super::attrs::{attr_i, attr_ints, attr_s};
use super::values::{Layout, Val};
use super::{unsupported, Compiler, R};
use crate::engine::buffers::BufId;
use tract_onnx::pb;

/// A 2-D window's placement over an `h × w` input.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Window {
    /// Kernel height and width.
    pub kernel: (usize, usize),
    /// Strides (y, x).
    pub stride: (usize, usize),
    /// Dilations (y, x).
    pub dilation: (usize, usize),
    /// Padding: top, left, bottom, right.
    pub pads: [usize; 4],
    /// Output height and width.
    pub out_hw: (usize, usize),
}

impl Window {
    /// Reads `strides`, `dilations`, `pads`, `auto_pad` and (pooling only) `ceil_mode`.
    pub(super) fn from_node(
        n: &pb::NodeProto,
        in_hw: (usize, usize),
        kernel: (usize, usize),
    ) -> R<Window> {
        let pair = |name: &str| -> R<(usize, usize)> {
            match attr_ints(n, name).as_deref() {
                None => Ok((1, 1)),
                Some([a, b]) if *a > 0 && *b > 0 => Ok((*a as usize, *b as usize)),
                Some(v) => unsupported(format!("{name} {v:?} (2-D, positive)")),
            }
        };
        let stride = pair("strides")?;
        let dilation = pair("dilations")?;
        if kernel.0 == 0 || kernel.1 == 0 {
            return unsupported("an empty kernel");
        }
        let ext = (
            (kernel.0 - 1) * dilation.0 + 1,
            (kernel.1 - 1) * dilation.1 + 1,
        );
        let (h, w) = in_hw;
        let auto = attr_s(n, "auto_pad").unwrap_or_else(|| "NOTSET".into());
        let pads: [usize; 4] = match auto.as_str() {
            "NOTSET" => match attr_ints(n, "pads").as_deref() {
                None => [0; 4],
                Some([t, l, b, r]) if [*t, *l, *b, *r].iter().all(|p| *p >= 0) => {
                    [*t as usize, *l as usize, *b as usize, *r as usize]
                }
                Some(p) => return unsupported(format!("pads {p:?}")),
            },
            "VALID" => [0; 4],
            "SAME_UPPER" | "SAME_LOWER" => {
                // The output is ceil(input / stride); the padding that takes, split with the
                // odd one at the end (UPPER) or the start (LOWER).
                let same = |size: usize, s: usize, e: usize| {
                    let o = size.div_ceil(s);
                    ((o - 1) * s + e).saturating_sub(size)
                };
                let (ty, tx) = (same(h, stride.0, ext.0), same(w, stride.1, ext.1));
                let (hy, hx) = if auto == "SAME_UPPER" {
                    (ty / 2, tx / 2)
                } else {
                    (ty - ty / 2, tx - tx / 2)
                };
                [hy, hx, ty - hy, tx - hx]
            }
            other => return unsupported(format!("auto_pad {other}")),
        };
        let (ph, pw) = (h + pads[0] + pads[2], w + pads[1] + pads[3]);
        if ph < ext.0 || pw < ext.1 {
            return unsupported("kernel larger than the padded input");
        }
        let ceil = attr_i(n, "ceil_mode").unwrap_or(0) != 0;
        let out = |padded: usize, e: usize, s: usize, size: usize, begin: usize| {
            let span = padded - e;
            let mut o = if ceil { span.div_ceil(s) } else { span / s } + 1;
            // With ceil_mode the last window must still start inside the input or its
            // leading padding (the rule PyTorch and the ONNX reference apply).
            if ceil && (o - 1) * s >= size + begin {
                o -= 1;
            }
            o
        };
        let out_hw = (
            out(ph, ext.0, stride.0, h, pads[0]),
            out(pw, ext.1, stride.1, w, pads[1]),
        );
        Ok(Window {
            kernel,
            stride,
            dilation,
            pads,
            out_hw,
        })
    }

    /// Whether any side is padded.
    pub(super) fn padded(&self) -> bool {
        self.pads.iter().any(|&p| p > 0)
    }
}

impl Compiler {
    /// The buffer holding image `x` (`[1, C, H, W]`) and its strides in floats (channel,
    /// row, column): planar or channels-last, materialising a lookup table first.
    pub(super) fn image(&mut self, x: &str) -> R<(BufId, (usize, usize, usize))> {
        let dims = self.dims(x)?;
        let (h, w) = (dims[2], dims[3]);
        if matches!(self.val(x)?, Val::Lut { .. }) {
            self.plain(x)?;
        }
        Ok(match self.val(x)? {
            Val::Buf {
                buf,
                layout: Layout::Plain,
                ..
            } => (*buf, (h * w, w, 1)),
            Val::Buf {
                buf,
                layout: Layout::Hwc { cs },
                ..
            } => (*buf, (1, w * cs, *cs)),
            _ => {
                let (b, _) = self.plain(x)?;
                (b, (h * w, w, 1))
            }
        })
    }
}
