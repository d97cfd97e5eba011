//! ONNX graph → [`Program`] for a batch of one.
//!
//! Covers the operators feed-forward policies are made of (Conv, Gemm, MatMul,
//! LayerNormalization, element-wise arithmetic and activations, Cast, Flatten, Reshape,
//! Squeeze/Unsqueeze, Identity). Anything else, or a use this compiler does not handle
//! (grouped convolution, broadcasting between two computed tensors, …), is reported as
//! [`Unsupported`] and the policy runs on tract instead.
//!
//! Layout decisions made here, which are where most of the speed comes from:
//! * a uint8 input feeding `Cast` and element-wise operations with constants (the `/255 −
//!   0.5` normalisation) becomes one 256-entry lookup table, exact to the bit;
//! * convolution outputs stay channels-last, and a Flatten of one feeding a dense layer is
//!   absorbed by permuting the dense weights at load time;
//! * ReLU/Tanh/Sigmoid after a convolution or dense layer, and a bias Add after a MatMul, are
//!   fused into that layer;
//! * buffers are reused as soon as their value is dead, element-wise steps run in place.

use super::buffers::{BufId, BufferPlanner};
use super::kernels::conv::{ConvGeometry, PackedConv};
use super::kernels::dense::PackedDense;
use super::kernels::elementwise::{Binary, ConstOperand, Grid, Unary};
use super::kernels::Activation;
use super::program::{InputSlot, Program, Step};
use std::collections::HashMap;
use std::sync::Arc;
use tract_onnx::pb;
use tract_onnx::prelude::{DatumType, Tensor};

/// Why the graph cannot be compiled natively.
#[derive(Debug, Clone, PartialEq)]
pub struct Unsupported(pub String);

type R<T> = Result<T, Unsupported>;

fn unsupported<T>(msg: impl Into<String>) -> R<T> {
    Err(Unsupported(msg.into()))
}

/// A constant: dims and values (as f32 and, for shape inputs, i64).
#[derive(Debug, Clone)]
struct Const {
    dims: Vec<usize>,
    f32s: Arc<Vec<f32>>,
    i64s: Option<Arc<Vec<i64>>>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Layout {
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
enum Val {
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
}

fn numel(dims: &[usize]) -> usize {
    dims.iter().product()
}

/// Compiles `graph` for an input of shape `input_dims` (batch dimension 1 included).
pub fn compile(
    graph: &pb::GraphProto,
    model_dir: Option<&str>,
    input_name: &str,
    input_u8: bool,
    input_dims: &[usize],
    output_name: &str,
) -> R<Program> {
    let mut c = Compiler::default();
    for t in &graph.initializer {
        let k = load_const(t, model_dir)?;
        c.vals.insert(t.name.clone(), Val::Const(k));
    }
    let input_slot = if input_u8 {
        c.vals.insert(
            input_name.to_string(),
            Val::InputU8 {
                dims: input_dims.to_vec(),
            },
        );
        InputSlot::U8
    } else {
        let buf = c.planner.take(numel(input_dims));
        c.vals.insert(
            input_name.to_string(),
            Val::Buf {
                buf,
                dims: input_dims.to_vec(),
                layout: Layout::Plain,
            },
        );
        // The input buffer is written by the caller before every run: never reuse it.
        c.planner.retain(buf);
        InputSlot::F32(buf)
    };
    for n in &graph.node {
        for i in n.input.iter().filter(|i| !i.is_empty()) {
            *c.uses.entry(i.clone()).or_default() += 1;
        }
    }
    *c.uses.entry(output_name.to_string()).or_default() += 1;
    for node in &graph.node {
        c.node(node).map_err(|Unsupported(m)| {
            Unsupported(format!("node `{}` ({}): {m}", node.name, node.op_type))
        })?;
    }
    let (buf, dims) = c.plain(output_name)?;
    let labels = c.steps.iter().map(describe).collect();
    Ok(Program {
        steps: c.steps,
        buffer_sizes: c.planner.sizes(),
        input: input_slot,
        input_len: numel(input_dims),
        output: (buf, numel(&dims)),
        labels,
    })
}

fn describe(s: &Step) -> String {
    match s {
        Step::Lut { .. } => "uint8 lookup (cast + normalise)".into(),
        Step::Unary { op, grid, .. } => format!("{op:?} x{}", grid.rows * grid.cols),
        Step::BinaryConst { op, grid, .. } => format!("{op:?} const x{}", grid.rows * grid.cols),
        Step::Binary { op, len, .. } => format!("{op:?} x{len}"),
        Step::Pad { chw, .. } => format!("pad {chw:?}"),
        Step::Conv { conv, .. } => {
            let g = &conv.geom;
            format!(
                "conv {}->{} k{:?} s{:?} out {:?} {:?}",
                g.cin, g.cout, g.kernel, g.stride, g.out_hw, conv.act
            )
        }
        Step::Dense { dense, .. } => format!("dense {}->{} {:?}", dense.k, dense.n, dense.act),
        Step::LayerNorm { rows, cols, .. } => format!("layer norm {rows}x{cols}"),
        Step::ToPlanar { c, pixels, .. } => format!("to planar {c}x{pixels}"),
    }
}

#[derive(Default)]
struct Compiler {
    vals: HashMap<String, Val>,
    uses: HashMap<String, usize>,
    planner: BufferPlanner,
    steps: Vec<Step>,
    /// Value written by the last step, when that step may absorb a following operation.
    fusable: Option<String>,
}

impl Compiler {
    fn val(&self, name: &str) -> R<&Val> {
        match self.vals.get(name) {
            Some(v) => Ok(v),
            None => unsupported(format!("input `{name}` is not computed before use")),
        }
    }

    fn konst(&self, name: &str) -> R<Option<Const>> {
        Ok(match self.val(name)? {
            Val::Const(k) => Some(k.clone()),
            _ => None,
        })
    }

    fn dims(&self, name: &str) -> R<Vec<usize>> {
        Ok(match self.val(name)? {
            Val::Const(k) => k.dims.clone(),
            Val::InputU8 { dims } | Val::Lut { dims, .. } | Val::Buf { dims, .. } => dims.clone(),
        })
    }

    fn push(&mut self, step: Step) {
        self.steps.push(step);
        self.fusable = None;
    }

    /// Last use of `name` by the current node: whether its buffer may be overwritten.
    fn is_last_use(&self, name: &str) -> bool {
        self.uses.get(name).copied() == Some(1)
            && match self.vals.get(name) {
                Some(Val::Buf { buf, .. }) => self.planner.refs(*buf) == 1,
                _ => false,
            }
    }

    /// Makes `name` a plain buffer (materialising a lookup table or a channels-last image).
    fn plain(&mut self, name: &str) -> R<(BufId, Vec<usize>)> {
        let v = self.val(name)?.clone();
        let (buf, dims) = match v {
            Val::Const(_) => return unsupported("a constant where a computed tensor is needed"),
            Val::InputU8 { .. } => {
                return unsupported("the uint8 input is used by something other than Cast")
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

    fn set(&mut self, name: &str, v: Val) {
        self.vals.insert(name.to_string(), v);
    }

    /// Frees the node's inputs whose last use this was.
    fn done_with(&mut self, node: &pb::NodeProto) {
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

    fn node(&mut self, n: &pb::NodeProto) -> R<()> {
        if !(n.domain.is_empty() || n.domain == "ai.onnx") {
            return unsupported(format!("operator domain `{}`", n.domain));
        }
        let out = match n.output.as_slice() {
            [o] => o.clone(),
            [o, rest @ ..]
                if rest
                    .iter()
                    .all(|r| r.is_empty() || !self.uses.contains_key(r)) =>
            {
                o.clone()
            }
            _ => return unsupported("more than one used output"),
        };
        let inp = |i: usize| -> R<&str> {
            match n.input.get(i) {
                Some(s) if !s.is_empty() => Ok(s.as_str()),
                _ => unsupported(format!("missing input {i}")),
            }
        };
        match n.op_type.as_str() {
            "Constant" => {
                let k = constant_node(n)?;
                self.set(&out, Val::Const(k));
            }
            "Identity" => self.alias(inp(0)?, &out, None)?,
            "Cast" => {
                let to = attr_i(n, "to").unwrap_or(0);
                if to != pb::tensor_proto::DataType::Float as i64 {
                    return unsupported(format!("Cast to type {to} (only to float)"));
                }
                match self.val(inp(0)?)?.clone() {
                    Val::InputU8 { dims } => {
                        let lut = Box::new(std::array::from_fn(|b| b as f32));
                        self.set(&out, Val::Lut { dims, lut });
                    }
                    Val::Buf { .. } => self.alias(inp(0)?, &out, None)?,
                    _ => return unsupported("Cast of a constant"),
                }
            }
            "Relu" => self.unary(n, &out, Unary::Relu)?,
            "Tanh" => self.unary(n, &out, Unary::Tanh)?,
            "Sigmoid" => self.unary(n, &out, Unary::Sigmoid)?,
            "Neg" => self.unary(n, &out, Unary::Neg)?,
            "Abs" => self.unary(n, &out, Unary::Abs)?,
            "Exp" => self.unary(n, &out, Unary::Exp)?,
            "LeakyRelu" => {
                let alpha = attr_f(n, "alpha").unwrap_or(0.01);
                self.unary(n, &out, Unary::LeakyRelu(alpha))?
            }
            "Clip" => {
                let mut lo = attr_f(n, "min").unwrap_or(f32::NEG_INFINITY);
                let mut hi = attr_f(n, "max").unwrap_or(f32::INFINITY);
                for (i, slot) in [(1usize, &mut lo), (2, &mut hi)] {
                    if let Some(name) = n.input.get(i).filter(|s| !s.is_empty()) {
                        match self.konst(name)? {
                            Some(k) if k.f32s.len() == 1 => *slot = k.f32s[0],
                            _ => return unsupported("Clip bounds must be scalar constants"),
                        }
                    }
                }
                self.unary(n, &out, Unary::Clip(lo, hi))?
            }
            "Add" => self.binary(n, &out, Binary::Add)?,
            "Sub" => self.binary(n, &out, Binary::Sub)?,
            "Mul" => self.binary(n, &out, Binary::Mul)?,
            "Div" => self.binary(n, &out, Binary::Div)?,
            "Flatten" => {
                let dims = self.dims(inp(0)?)?;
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
                self.reshape_to(n, &out, new)?;
            }
            "Reshape" => {
                let dims = self.dims(inp(0)?)?;
                let Some(shape) = self.konst(inp(1)?)?.and_then(|k| k.i64s) else {
                    return unsupported("Reshape to a computed shape");
                };
                let allow_zero = attr_i(n, "allowzero").unwrap_or(0) != 0;
                let new = resolve_reshape(&dims, &shape, allow_zero)?;
                self.reshape_to(n, &out, new)?;
            }
            "Squeeze" | "Unsqueeze" => {
                let dims = self.dims(inp(0)?)?;
                let axes: Vec<i64> = match n.input.get(1).filter(|s| !s.is_empty()) {
                    Some(name) => match self.konst(name)?.and_then(|k| k.i64s) {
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
                self.reshape_to(n, &out, new)?;
            }
            "Conv" => self.conv(n, &out)?,
            "Gemm" => self.gemm(n, &out)?,
            "MatMul" => self.matmul(n, &out)?,
            "LayerNormalization" => self.layer_norm(n, &out)?,
            other => return unsupported(format!("operator {other} has no native kernel")),
        }
        self.done_with(n);
        Ok(())
    }

    /// `out` is `src` under another name (and maybe another shape).
    fn alias(&mut self, src: &str, out: &str, dims: Option<Vec<usize>>) -> R<()> {
        let mut v = self.val(src)?.clone();
        match &mut v {
            Val::Buf { buf, dims: d, .. } => {
                self.planner.retain(*buf);
                if let Some(new) = dims {
                    *d = new;
                }
            }
            Val::Lut { dims: d, .. } | Val::InputU8 { dims: d } => {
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

    fn reshape_to(&mut self, n: &pb::NodeProto, out: &str, new: Vec<usize>) -> R<()> {
        let src = n.input[0].as_str();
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

    /// Grid covering a value's logical elements in memory, and its channel count for
    /// per-channel constants (channels-last layouts only).
    fn grid_of(&self, name: &str) -> R<(BufId, Grid)> {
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

    fn unary(&mut self, n: &pb::NodeProto, out: &str, op: Unary) -> R<()> {
        let src = n.input[0].as_str();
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

    fn binary(&mut self, n: &pb::NodeProto, out: &str, op: Binary) -> R<()> {
        let (a, b) = (
            n.input[0].as_str(),
            n.input.get(1).map(String::as_str).unwrap_or(""),
        );
        let (ka, kb) = (self.konst(a)?, self.konst(b)?);
        let (dyn_name, k, const_left) = match (ka, kb) {
            (None, Some(k)) => (a, k, false),
            (Some(k), None) => (b, k, true),
            (None, None) => return self.binary_dynamic(a, b, out, op),
            (Some(_), Some(_)) => return unsupported("arithmetic between two constants"),
        };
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

    fn conv(&mut self, n: &pb::NodeProto, out: &str) -> R<()> {
        let x = n.input[0].as_str();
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
        if attr_i(n, "group").unwrap_or(1) != 1 {
            return unsupported("grouped convolution");
        }
        let dims = self.dims(x)?;
        if dims.len() != 4 || w.dims.len() != 4 || dims[0] != 1 {
            return unsupported(format!(
                "Conv on {dims:?} with weights {:?} (2-D only)",
                w.dims
            ));
        }
        let (c, h, wd) = (dims[1], dims[2], dims[3]);
        let (cout, cin, kh, kw) = (w.dims[0], w.dims[1], w.dims[2], w.dims[3]);
        if cin != c {
            return unsupported(format!("Conv weights take {cin} channels, input has {c}"));
        }
        let pair = |name: &str, default: i64| -> R<(usize, usize)> {
            match attr_ints(n, name).as_deref() {
                None => Ok((default as usize, default as usize)),
                Some([a, b]) if *a >= 0 && *b >= 0 => Ok((*a as usize, *b as usize)),
                Some(v) => unsupported(format!("{name} {v:?}")),
            }
        };
        let stride = pair("strides", 1)?;
        let dil = pair("dilations", 1)?;
        if stride.0 == 0 || stride.1 == 0 || dil.0 == 0 || dil.1 == 0 {
            return unsupported("zero stride or dilation");
        }
        let ext = ((kh - 1) * dil.0 + 1, (kw - 1) * dil.1 + 1);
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
                let same = |size: usize, s: usize, e: usize| {
                    let o = size.div_ceil(s);
                    ((o - 1) * s + e).saturating_sub(size)
                };
                let (ty, tx) = (same(h, stride.0, ext.0), same(wd, stride.1, ext.1));
                let (hy, hx) = if auto == "SAME_UPPER" {
                    (ty / 2, tx / 2)
                } else {
                    (ty - ty / 2, tx - tx / 2)
                };
                [hy, hx, ty - hy, tx - hx]
            }
            other => return unsupported(format!("auto_pad {other}")),
        };
        let (ph, pw) = (h + pads[0] + pads[2], wd + pads[1] + pads[3]);
        if ph < ext.0 || pw < ext.1 {
            return unsupported("kernel larger than the padded input");
        }
        let out_hw = ((ph - ext.0) / stride.0 + 1, (pw - ext.1) / stride.1 + 1);

        // Where the (padded) input lives and with which strides.
        if matches!(self.val(x)?, Val::Lut { .. }) {
            self.plain(x)?;
        }
        let (src_buf, strides) = match self.val(x)? {
            Val::Buf {
                buf,
                layout: Layout::Plain,
                ..
            } => (*buf, (h * wd, wd, 1)),
            Val::Buf {
                buf,
                layout: Layout::Hwc { cs },
                ..
            } => (*buf, (1, wd * cs, *cs)),
            _ => {
                let (b, _) = self.plain(x)?;
                (b, (h * wd, wd, 1))
            }
        };
        let (in_buf, in_strides, padded_tmp) = if pads.iter().any(|&p| p > 0) {
            let len = ph * pw * c;
            let dst = self.planner.take(len);
            self.push(Step::Pad {
                src: src_buf,
                dst,
                chw: (c, h, wd),
                strides,
                top_left: (pads[0], pads[1]),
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
            stride,
            dilation: dil,
            out_hw,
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
        let conv = PackedConv::new(geom, &w.f32s, bias_vals);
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
                dims: vec![1, cout, out_hw.0, out_hw.1],
                layout: Layout::Hwc { cs: cout_pad },
            },
        );
        self.fusable = Some(out.to_string());
        Ok(())
    }

    /// A dense layer from `x` with logical weights `w(k, n)`.
    fn dense(
        &mut self,
        x: &str,
        out: &str,
        n_out: usize,
        w: impl Fn(usize, usize) -> f32,
        bias: Option<Vec<f32>>,
    ) -> R<()> {
        let dims = self.dims(x)?;
        if dims.len() != 2 || dims[0] != 1 {
            return unsupported(format!("dense layer on {dims:?} (needs [1, K])"));
        }
        let k = dims[1];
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
                dims: vec![1, n_out],
                layout: Layout::Plain,
            },
        );
        self.fusable = Some(out.to_string());
        Ok(())
    }

    fn gemm(&mut self, n: &pb::NodeProto, out: &str) -> R<()> {
        let a = n.input[0].as_str();
        let Some(b) = n.input.get(1).map(|s| self.konst(s)).transpose()?.flatten() else {
            return unsupported("Gemm B must be constant");
        };
        if attr_i(n, "transA").unwrap_or(0) != 0 {
            return unsupported("Gemm transA");
        }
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
        let dims = self.dims(a)?;
        if dims.len() != 2 || dims[1] != kb {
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
        self.dense(a, out, nb, weight, bias)
    }

    fn matmul(&mut self, n: &pb::NodeProto, out: &str) -> R<()> {
        let a = n.input[0].as_str();
        let Some(b) = n.input.get(1).map(|s| self.konst(s)).transpose()?.flatten() else {
            return unsupported("MatMul right operand must be constant");
        };
        if b.dims.len() != 2 {
            return unsupported("MatMul right operand must be 2-D");
        }
        let (kb, nb) = (b.dims[0], b.dims[1]);
        let dims = self.dims(a)?;
        if dims.last() != Some(&kb) {
            return unsupported(format!("MatMul {dims:?} by {:?}", b.dims));
        }
        let bw = b.f32s.clone();
        self.dense(a, out, nb, move |k, j| bw[k * nb + j], None)
    }

    fn layer_norm(&mut self, n: &pb::NodeProto, out: &str) -> R<()> {
        let x = n.input[0].as_str();
        let dims = self.dims(x)?;
        let mut axis = attr_i(n, "axis").unwrap_or(-1);
        if axis < 0 {
            axis += dims.len() as i64;
        }
        if axis != dims.len() as i64 - 1 {
            return unsupported("LayerNormalization over more than the last axis");
        }
        if attr_i(n, "stash_type").unwrap_or(1) != 1 {
            return unsupported("LayerNormalization stash_type");
        }
        let cols = dims[dims.len() - 1];
        let param = |i: usize| -> R<Option<Vec<f32>>> {
            match n.input.get(i).filter(|s| !s.is_empty()) {
                None => Ok(None),
                Some(s) => match self.konst(s)? {
                    Some(k) if k.f32s.len() == cols => Ok(Some(k.f32s.to_vec())),
                    _ => unsupported(
                        "LayerNormalization scale and bias must be constants of the last axis",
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
fn expand(k: &Const, dims: &[usize]) -> Vec<f32> {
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

fn attr<'a>(n: &'a pb::NodeProto, name: &str) -> Option<&'a pb::AttributeProto> {
    n.attribute.iter().find(|a| a.name == name)
}
fn attr_i(n: &pb::NodeProto, name: &str) -> Option<i64> {
    attr(n, name).map(|a| a.i)
}
fn attr_f(n: &pb::NodeProto, name: &str) -> Option<f32> {
    attr(n, name).map(|a| a.f)
}
fn attr_ints(n: &pb::NodeProto, name: &str) -> Option<Vec<i64>> {
    attr(n, name).map(|a| a.ints.clone())
}
fn attr_s(n: &pb::NodeProto, name: &str) -> Option<String> {
    attr(n, name).map(|a| String::from_utf8_lossy(&a.s).into_owned())
}

fn constant_node(n: &pb::NodeProto) -> R<Const> {
    if let Some(t) = attr(n, "value").and_then(|a| a.t.as_ref()) {
        return load_const(t, None);
    }
    if let Some(a) = attr(n, "value_float") {
        return Ok(Const {
            dims: vec![],
            f32s: Arc::new(vec![a.f]),
            i64s: None,
        });
    }
    if let Some(a) = attr(n, "value_floats") {
        return Ok(Const {
            dims: vec![a.floats.len()],
            f32s: Arc::new(a.floats.clone()),
            i64s: None,
        });
    }
    if let Some(a) = attr(n, "value_int") {
        return Ok(Const {
            dims: vec![],
            f32s: Arc::new(vec![a.i as f32]),
            i64s: Some(Arc::new(vec![a.i])),
        });
    }
    if let Some(a) = attr(n, "value_ints") {
        return Ok(Const {
            dims: vec![a.ints.len()],
            f32s: Arc::new(a.ints.iter().map(|&v| v as f32).collect()),
            i64s: Some(Arc::new(a.ints.clone())),
        });
    }
    unsupported("Constant without a numeric value")
}

fn load_const(t: &pb::TensorProto, model_dir: Option<&str>) -> R<Const> {
    use pb::tensor_proto::DataType as D;
    let dt =
        D::try_from(t.data_type).map_err(|_| Unsupported(format!("tensor `{}` type", t.name)))?;
    // tract's loader panics on exotic element types: only hand it the numeric ones.
    if !matches!(
        dt,
        D::Float | D::Double | D::Float16 | D::Uint8 | D::Int8 | D::Int32 | D::Int64
    ) {
        return unsupported(format!("constant `{}` of type {dt:?}", t.name));
    }
    let resolver = tract_onnx::data_resolver::MmapDataResolver;
    let tensor: Tensor = tract_onnx::tensor::load_tensor(&resolver, t, model_dir)
        .map_err(|e| Unsupported(format!("constant `{}`: {e}", t.name)))?;
    let dims = tensor.shape().to_vec();
    let f32s =
        to_vec::<f32>(&tensor).map_err(|e| Unsupported(format!("constant `{}`: {e}", t.name)))?;
    let i64s = if matches!(dt, D::Int64 | D::Int32 | D::Int8 | D::Uint8) {
        Some(Arc::new(
            to_vec::<i64>(&tensor).map_err(|e| Unsupported(e.to_string()))?,
        ))
    } else {
        None
    };
    Ok(Const {
        dims,
        f32s: Arc::new(f32s),
        i64s,
    })
}

fn to_vec<T: tract_onnx::prelude::Datum + Copy>(t: &Tensor) -> Result<Vec<T>, String> {
    let cast = if t.datum_type() == DatumType::F16 && T::datum_type() == DatumType::I64 {
        return Err("f16 used as integers".into());
    } else {
        t.cast_to::<T>().map_err(|e| e.to_string())?
    };
    let view = cast.to_plain_array_view::<T>().map_err(|e| e.to_string())?;
    Ok(view.iter().copied().collect())
}

#[cfg(test)]
mod tests {
    use super::*;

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
