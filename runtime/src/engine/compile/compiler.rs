//! The compiler's state while it walks the graph: what each value is, how often it is still
//! used, the buffers planned so far and the steps emitted. The operator families add their
//! methods in their own files.

use super::super::buffers::{BufId, BufferPlanner};
use super::super::kernels::elementwise::Grid;
use super::super::program::Step;
use super::values::{numel, Const, Layout, Val};
use super::{unsupported, R};
use std::collections::{HashMap, HashSet};
use tract_onnx::pb;

/// Compilation state.
#[derive(Default)]
pub(super) struct Compiler {
    pub(super) vals: HashMap<String, Val>,
    pub(super) uses: HashMap<String, usize>,
    pub(super) planner: BufferPlanner,
    pub(super) steps: Vec<Step>,
    /// Value written by the last step, when that step may absorb a following operation.
    pub(super) fusable: Option<String>,
    /// The values whose contents the output depends on ([`super::fold::needed_by_value`]).
    pub(super) needed: HashSet<String>,
}

impl Compiler {
    pub(super) fn val(&self, name: &str) -> R<&Val> {
        match self.vals.get(name) {
            Some(v) => Ok(v),
            None => unsupported(format!("input `{name}` is not computed before use")),
        }
    }

    pub(super) fn konst(&self, name: &str) -> R<Option<Const>> {
        Ok(match self.val(name)? {
            Val::Const(k) => Some(k.clone()),
            _ => None,
        })
    }

    pub(super) fn dims(&self, name: &str) -> R<Vec<usize>> {
        Ok(match self.val(name)? {
            Val::Const(k) => k.dims.clone(),
            Val::InputU8 { dims }
            | Val::Lut { dims, .. }
            | Val::Buf { dims, .. }
            | Val::ShapeOnly { dims } => dims.clone(),
        })
    }

    pub(super) fn push(&mut self, step: Step) {
        self.steps.push(step);
        self.fusable = None;
    }

    /// Last use of `name` by the current node: whether its buffer may be overwritten.
    pub(super) fn is_last_use(&self, name: &str) -> bool {
        self.uses.get(name).copied() == Some(1)
            && match self.vals.get(name) {
                Some(Val::Buf { buf, .. }) => self.planner.refs(*buf) == 1,
                _ => false,
            }
    }

    /// Makes `name` a plain buffer (materialising a lookup table or a channels-last image).
    pub(super) fn plain(&mut self, name: &str) -> R<(BufId, Vec<usize>)> {
        let v = self.val(name)?.clone();
        let (buf, dims) = match v {
            Val::Const(_) => return unsupported("a constant where a computed tensor is needed"),
            Val::InputU8 { .. } => {
                return unsupported("the uint8 input is used by something other than Cast")
            }
            Val::ShapeOnly { .. } => {
                return unsupported("a value computed only for its shape is read")
            }
            Val::Lut { dims, lut } => {
                let buf = self.planner.take(numel(&dims));
                self.push(Step::Lut { dst: buf, lut });
                (buf, dims)
            }
            Val::Buf {
                buf,
                dims,
                layout: Layout::Plain,
            } => return Ok((buf, dims)),
            Val::Buf { buf, dims, layout } => {
                let (c, cs, pixels) = match layout {
                    Layout::Hwc { cs } => (dims[1], cs, dims[2] * dims[3]),
                    Layout::FlatHwc { c, cs, h, w } => (c, cs, h * w),
                    Layout::Plain => unreachable!(),
                };
                let dst = self.planner.take(numel(&dims));
                self.push(Step::ToPlanar {
                    src: buf,
                    dst,
                    c,
                    cs,
                    pixels,
                });
                self.planner.release(buf);
                (dst, dims)
            }
        };
        self.vals.insert(
            name.to_string(),
            Val::Buf {
                buf,
                dims: dims.clone(),
                layout: Layout::Plain,
            },
        );
        Ok((buf, dims))
    }

    pub(super) fn set(&mut self, name: &str, v: Val) {
        self.vals.insert(name.to_string(), v);
    }

    /// Forgets a value the compiler made for itself (not in the graph), freeing its buffer.
    pub(super) fn drop_value(&mut self, name: &str) {
        self.uses.remove(name);
        if let Some(Val::Buf { buf, .. }) = self.vals.remove(name) {
            self.planner.release(buf);
        }
    }

    /// Frees the node's inputs whose last use this was.
    pub(super) fn done_with(&mut self, node: &pb::NodeProto) {
        for i in node.input.iter().filter(|i| !i.is_empty()) {
            let left = self.uses.get_mut(i).map(|u| {
                *u -= 1;
                *u
            });
            if left == Some(0) {
                if let Some(Val::Buf { buf, .. }) = self.vals.remove(i) {
                    self.planner.release(buf);
                }
            }
        }
    }

    pub(super) fn alias(&mut self, src: &str, out: &str, dims: Option<Vec<usize>>) -> R<()> {
        let mut v = self.val(src)?.clone();
        match &mut v {
            Val::Buf { buf, dims: d, .. } => {
                self.planner.retain(*buf);
                if let Some(new) = dims {
                    *d = new;
                }
            }
            Val::Lut { dims: d, .. } | Val::InputU8 { dims: d } | Val::ShapeOnly { dims: d } => {
                if let Some(new) = dims {
                    *d = new;
                }
            }
            Val::Const(k) => {
                if let Some(new) = dims {
                    k.dims = new;
                }
            }
        }
        if self.fusable.as_deref() == Some(src) {
            self.fusable = Some(out.to_string());
        }
        self.set(out, v);
        Ok(())
    }

    pub(super) fn grid_of(&self, name: &str) -> R<(BufId, Grid)> {
        match self.val(name)? {
            Val::Buf {
                buf,
                dims,
                layout: Layout::Plain,
            } => Ok((*buf, Grid::flat(numel(dims)))),
            Val::Buf {
                buf,
                dims,
                layout: Layout::Hwc { cs },
            } => Ok((
                *buf,
                Grid {
                    rows: dims[2] * dims[3],
                    cols: dims[1],
                    stride: *cs,
                },
            )),
            Val::Buf {
                buf,
                layout: Layout::FlatHwc { c, cs, h, w },
                ..
            } => Ok((
                *buf,
                Grid {
                    rows: h * w,
                    cols: *c,
                    stride: *cs,
                },
            )),
            _ => unsupported("not a computed tensor"),
        }
    }
}
