//! `Conv`: 2-D convolution with constant weights, any padding form, strides and dilations;
//! output channels-last.

use super::super::kernels::conv::{ConvGeometry, PackedConv};
use super::super::program::Step;
use super::attrs::{attr_i, attr_ints, input};
use super::values::{Layout, Val};
use super::window::Window;
use super::{unsupported, Compiler, R};
use tract_onnx::pb;

impl Compiler {
    pub(super) fn conv(&mut self, n: &pb::NodeProto, out: &str) -> R<()> {
        let x = input(n, 0)?;
        let Some(w) = n.input.get(1).map(|s| self.konst(s)).transpose()?.flatten() else {
            return unsupported("Conv weights must be constant");
        };
        let bias = match n.input.get(2).filter(|s| !s.is_empty()) {
            Some(s) => match self.konst(s)? {
                Some(b) => Some(b),
                None => return unsupported("Conv bias must be constant"),
            },
            None => None,
        };
        let dims = self.dims(x)?;
        if dims.len() != 4 || w.dims.len() != 4 || dims[0] != 1 {
            return unsupported(format!(
                "Conv on {dims:?} with weights {:?} (2-D only)",
                w.dims
            ));
        }
        let (c, h, wd) = (dims[1], dims[2], dims[3]);
        let (cout, cin_per_group, kh, kw) = (w.dims[0], w.dims[1], w.dims[2], w.dims[3]);
        let group = attr_i(n, "group").unwrap_or(1);
        let groups = usize::try_from(group).unwrap_or(0);
        if groups == 0 || c % groups != 0 || cout % groups != 0 || cin_per_group * groups != c {
            return unsupported(format!(
                "Conv of {c} channels, group {group}, weights {:?}",
                w.dims
            ));
        }
        if let Some(k) = attr_ints(n, "kernel_shape") {
            if k != [kh as i64, kw as i64] {
                return unsupported(format!("kernel_shape {k:?} against weights {:?}", w.dims));
            }
        }
        let win = Window::from_node(n, (h, wd), (kh, kw))?;
        let (ph, pw) = (
            h + win.pads[0] + win.pads[2],
            wd + win.pads[1] + win.pads[3],
        );

        let (src_buf, strides) = self.image(x)?;
        let (in_buf, in_strides, padded_tmp) = if win.padded() {
            let len = ph * pw * c;
            let dst = self.planner.take(len);
            self.push(Step::Pad {
                src: src_buf,
                dst,
                chw: (c, h, wd),
                strides,
                top_left: (win.pads[0], win.pads[1]),
                padded_w: pw,
                len,
            });
            (dst, (1, pw * c, c), Some(dst))
        } else {
            (src_buf, strides, None)
        };
        let cout_pad = cout.div_ceil(16) * 16;
        let geom = ConvGeometry {
            cin: c,
            in_hw: (ph, pw),
            in_strides,
            cout,
            cout_pad,
            kernel: (kh, kw),
            stride: win.stride,
            dilation: win.dilation,
            out_hw: win.out_hw,
        };
        let bias_vals = match &bias {
            Some(b) if b.f32s.len() == cout => Some(b.f32s.as_slice()),
            Some(b) => {
                return unsupported(format!(
                    "Conv bias of {} values for {cout} channels",
                    b.f32s.len()
                ))
            }
            None => None,
        };
        // A grouped convolution runs as a full one whose weights are zero between groups:
        // `groups` times the work, which a policy's rare grouped layer can afford.
        let full_w = if groups == 1 {
            w.f32s.to_vec()
        } else {
            block_diagonal(&w.f32s, cout, groups, cin_per_group, kh * kw)
        };
        let conv = PackedConv::new(geom, &full_w, bias_vals);
        let dst = self.planner.take(conv.geom.out_len());
        self.push(Step::Conv {
            src: in_buf,
            dst,
            conv: Box::new(conv),
        });
        if let Some(tmp) = padded_tmp {
            self.planner.release(tmp);
        }
        self.set(
            out,
            Val::Buf {
                buf: dst,
                dims: vec![1, cout, win.out_hw.0, win.out_hw.1],
                layout: Layout::Hwc { cs: cout_pad },
            },
        );
        self.fusable = Some(out.to_string());
        Ok(())
    }
}

/// Grouped weights `[cout][cin/groups][taps]` as full ones `[cout][cin][taps]`, zero where an
/// output channel's group does not read the input channel.
fn block_diagonal(
    w: &[f32],
    cout: usize,
    groups: usize,
    cin_per_group: usize,
    taps: usize,
) -> Vec<f32> {
    let cin = cin_per_group * groups;
    let cout_per_group = cout / groups;
    let mut full = vec![0.0; cout * cin * taps];
    for co in 0..cout {
        let first_in = (co / cout_per_group) * cin_per_group;
        for ci in 0..cin_per_group {
            let src = &w[(co * cin_per_group + ci) * taps..][..taps];
            full[(co * cin + first_in + ci) * taps..][..taps].copy_from_slice(src);
        }
    }
    full
}
