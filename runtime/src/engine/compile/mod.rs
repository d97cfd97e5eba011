//! ONNX graph → [`Program`] for a batch of one.
//!
//! Each operator family compiles in its own file, and [`OPERATORS`] is the one table that
//! says which ONNX operator goes where: an operator not in it, or a use of one that its file
//! does not handle (broadcasting between two computed tensors, a computed weight, …), is
//! reported as [`Unsupported`] and the policy runs on tract instead. Before the table, shape
//! arithmetic (`Shape`, `Gather`, `Concat`, `ConstantOfShape`, … on constants and known
//! shapes, as PyTorch's exporters write it) is evaluated into constants ([`fold`]).
//!
//! Layout decisions made here, which are where most of the speed comes from:
//! * a uint8 input feeding `Cast` and element-wise operations with constants (the `/255 −
//!   0.5` normalisation) becomes one 256-entry lookup table, exact to the bit;
//! * convolution outputs stay channels-last, and a Flatten of one feeding a dense layer is
//!   absorbed by permuting the dense weights at load time;
//! * activations after a convolution or dense layer, a bias Add after a MatMul, and a
//!   BatchNormalization after either are fused into that layer;
//! * buffers are reused as soon as their value is dead, element-wise steps run in place.

mod attrs;
mod compiler;
#[cfg(test)]
mod conformance;
mod constants;
mod conv;
mod dense;
mod elementwise;
mod fold;
mod layer_norm_pattern;
mod norm;
mod pool;
mod shape;
#[cfg(test)]
mod tests;
mod values;
mod window;

use super::kernels::elementwise::{Binary, Unary};
use super::program::{InputSlot, Program, Step};
use compiler::Compiler;
use constants::load_const;
use tract_onnx::pb;
use values::{numel, Layout, Val};

/// Why the graph cannot be compiled natively.
#[derive(Debug, Clone, PartialEq)]
pub struct Unsupported(pub String);

type R<T> = Result<T, Unsupported>;

fn unsupported<T>(msg: impl Into<String>) -> R<T> {
    Err(Unsupported(msg.into()))
}

/// Compiles one node: the compiler, the node, and the name of its (single used) output.
/// Shape arithmetic never reaches this table: [`fold`] evaluates it first.
type OpCompiler = fn(&mut Compiler, &pb::NodeProto, &str) -> R<()>;

/// Every ONNX operator the native engine compiles, and the function that does it.
const OPERATORS: &[(&str, OpCompiler)] = &[
    ("Constant", constants::constant),
    ("Identity", shape::identity),
    ("Cast", shape::cast),
    ("Flatten", shape::flatten),
    ("Reshape", shape::reshape),
    ("Expand", shape::expand),
    ("Transpose", shape::transpose),
    ("Squeeze", shape::squeeze_or_unsqueeze),
    ("Unsqueeze", shape::squeeze_or_unsqueeze),
    ("Relu", |c, n, o| c.unary(n, o, Unary::Relu)),
    ("Tanh", |c, n, o| c.unary(n, o, Unary::Tanh)),
    ("Sigmoid", |c, n, o| c.unary(n, o, Unary::Sigmoid)),
    ("Neg", |c, n, o| c.unary(n, o, Unary::Neg)),
    ("Abs", |c, n, o| c.unary(n, o, Unary::Abs)),
    ("Exp", |c, n, o| c.unary(n, o, Unary::Exp)),
    ("Softplus", |c, n, o| c.unary(n, o, Unary::Softplus)),
    ("LeakyRelu", elementwise::leaky_relu),
    ("Elu", elementwise::elu),
    ("Clip", elementwise::clip),
    ("Add", |c, n, o| c.binary(n, o, Binary::Add)),
    ("Sub", |c, n, o| c.binary(n, o, Binary::Sub)),
    ("Mul", |c, n, o| c.binary(n, o, Binary::Mul)),
    ("Div", |c, n, o| c.binary(n, o, Binary::Div)),
    ("Conv", |c, n, o| c.conv(n, o)),
    ("Gemm", |c, n, o| c.gemm(n, o)),
    ("MatMul", |c, n, o| c.matmul(n, o)),
    ("LayerNormalization", |c, n, o| c.layer_norm(n, o)),
    ("BatchNormalization", |c, n, o| c.batch_norm(n, o)),
    ("MaxPool", |c, n, o| c.pool(n, o)),
    ("AveragePool", |c, n, o| c.pool(n, o)),
];

/// The names of the operators the native engine compiles (some uses of them may still fall
/// back to tract).
#[cfg(test)]
pub fn native_operators() -> impl Iterator<Item = &'static str> {
    OPERATORS.iter().map(|(name, _)| *name)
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
    let nodes = layer_norm_pattern::fuse(
        &graph.node,
        |name| c.constant_value(name, &graph.node),
        &[output_name],
    );
    c.needed = fold::needed_by_value(&nodes, output_name);
    for n in &nodes {
        for i in n.input.iter().filter(|i| !i.is_empty()) {
            *c.uses.entry(i.clone()).or_default() += 1;
        }
    }
    *c.uses.entry(output_name.to_string()).or_default() += 1;
    for node in &nodes {
        c.node(node).map_err(|Unsupported(m)| {
            Unsupported(format!("node `{}` ({}): {m}", node.name, node.op_type))
        })?;
    }
    let (buf, dims) = c.plain(output_name)?;
    check_sizes(&c.planner.sizes())?;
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

/// Refuses a program whose buffers exceed [`crate::limits`] before anything is allocated
/// (the planner only counts sizes; [`Program::buffers`] allocates them).
fn check_sizes(sizes: &[usize]) -> R<()> {
    use crate::limits::{MAX_PROGRAM_ELEMENTS, MAX_TENSOR_ELEMENTS};
    if let Some(big) = sizes.iter().find(|&&n| n > MAX_TENSOR_ELEMENTS) {
        return unsupported(format!(
            "a tensor of {big} elements exceeds the runtime's limit of {MAX_TENSOR_ELEMENTS}"
        ));
    }
    let total = sizes.iter().try_fold(0usize, |a, &n| a.checked_add(n));
    if total.is_none_or(|t| t > MAX_PROGRAM_ELEMENTS) {
        return unsupported(format!(
            "the program's buffers exceed the runtime's limit of {MAX_PROGRAM_ELEMENTS} elements"
        ));
    }
    Ok(())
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
        Step::Pool { pool, .. } => format!(
            "{:?} pool {}x{:?} k{:?} s{:?} out {:?}",
            pool.kind, pool.channels, pool.in_hw, pool.kernel, pool.stride, pool.out_hw
        ),
        Step::LayerNorm { rows, cols, .. } => format!("layer norm {rows}x{cols}"),
        Step::ToPlanar { c, pixels, .. } => format!("to planar {c}x{pixels}"),
    }
}

impl Compiler {
    /// Compiles one node through [`OPERATORS`], then frees the inputs it used last.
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
        if let Some(k) = self.fold(n)? {
            self.set(&out, Val::Const(k));
            self.done_with(n);
            return Ok(());
        }
        if !n.output.iter().any(|o| self.needed.contains(o)) {
            if let Some(dims) = self.shape_only_dims(n)? {
                self.set_shape_only(&out, dims);
                self.done_with(n);
                return Ok(());
            }
        }
        let Some((_, compile_op)) = OPERATORS.iter().find(|(name, _)| *name == n.op_type) else {
            return unsupported(format!("operator {} has no native kernel", n.op_type));
        };
        compile_op(self, n, &out)?;
        self.done_with(n);
        Ok(())
    }
}
