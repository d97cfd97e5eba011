//! `MaxPool` and `AveragePool` over 2-D images, output channels-last.

use super::super::kernels::pool::{Pool, PoolKind};
use super::super::program::Step;
use super::attrs::{attr_i, attr_ints, input};
use super::values::{Layout, Val};
use super::window::Window;
use super::{unsupported, Compiler, R};
use tract_onnx::pb;

impl Compiler {
    pub(super) fn pool(&mut self, n: &pb::NodeProto, out: &str) -> R<()> {
        let x = input(n, 0)?;
        let dims = self.dims(x)?;
        if dims.len() != 4 || dims[0] != 1 {
            return unsupported(format!("{} on {dims:?} (2-D images only)", n.op_type));
        }
        let kind = if n.op_type == "MaxPool" {
            PoolKind::Max
        } else {
            if attr_ints(n, "dilations").is_some_and(|d| d.iter().any(|&v| v != 1)) {
                // Dilated average pooling (opset 19) is rare; tract is the judge of it.
                return unsupported("dilated AveragePool");
            }
            PoolKind::Average {
                count_pad: attr_i(n, "count_include_pad").unwrap_or(0) != 0,
            }
        };
        let kernel = match attr_ints(n, "kernel_shape").as_deref() {
            Some([kh, kw]) if *kh > 0 && *kw > 0 => (*kh as usize, *kw as usize),
            k => return unsupported(format!("kernel_shape {k:?} (2-D, positive)")),
        };
        let (c, h, w) = (dims[1], dims[2], dims[3]);
        let win = Window::from_node(n, (h, w), kernel)?;
        let (src, in_strides) = self.image(x)?;
        let pool = Pool {
            kind,
            channels: c,
            in_hw: (h, w),
            in_strides,
            kernel,
            stride: win.stride,
            dilation: win.dilation,
            pad_begin: (win.pads[0], win.pads[1]),
            pad_end: (win.pads[2], win.pads[3]),
            out_hw: win.out_hw,
        };
        let dst = self.planner.take(pool.out_len());
        self.push(Step::Pool {
            src,
            dst,
            pool: Box::new(pool),
        });
        self.set(
            out,
            Val::Buf {
                buf: dst,
                dims: vec![1, c, win.out_hw.0, win.out_hw.1],
                layout: Layout::Hwc { cs: c },
            },
        );
        Ok(())
    }
}
