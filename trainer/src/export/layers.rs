//! One function per exported layer. Each appends its node(s) to the graph, checks its weights
//! against the shape of the value it consumes, and returns the value it produces, so the
//! policy graph reads like the network's forward pass.

use runtime::contract::{PIXEL_DIVISOR, PIXEL_SHIFT};
use tract_onnx::pb::tensor_proto::DataType;

use super::error::ExportError;
use super::graph::GraphBuilder;
use super::weights::initializer;
use crate::nets::layers::{Conv3x3, LayerNorm, Linear};
use runtime::onnx_proto::{attr_float, attr_int, attr_ints, f32_tensor};

/// LayerNorm's ε in the trainer's networks (`nets::layers::LayerNorm::forward`, PyTorch's
/// default).
pub const LAYER_NORM_EPS: f32 = 1e-5;

/// A value in the graph with its static shape (batch dimension included).
#[derive(Debug, Clone, PartialEq)]
pub struct Value {
    /// The value's name.
    pub name: String,
    /// Its shape.
    pub dims: Vec<i64>,
}

impl Value {
    /// A value `name` of shape `dims`.
    pub fn new(name: &str, dims: Vec<i64>) -> Self {
        Self {
            name: name.to_string(),
            dims,
        }
    }
}

fn rank_error(layer: &str, x: &Value, rank: usize) -> ExportError {
    ExportError::Graph(format!(
        "{layer} needs a rank-{rank} input, `{}` is {:?}",
        x.name, x.dims
    ))
}

/// `Cast(u8 → f32) → Div(255) → Sub(0.5)`: the contract's pixel normalisation
/// ([`runtime::contract::normalize_pixel`]), the same f32 operations in the same order as the
/// encoder's `obs / 255 − 0.5`, so the two agree bit for bit.
pub fn normalize_pixels(g: &mut GraphBuilder, x: &Value, name: &str) -> Value {
    let cast = g.node(
        "Cast",
        &[&x.name],
        &format!("{name}.cast"),
        vec![attr_int("to", DataType::Float as i64)],
    );
    let divisor = g.constant(f32_tensor(
        &format!("{name}.divisor"),
        &[],
        vec![PIXEL_DIVISOR],
    ));
    let scaled = g.node("Div", &[&cast, &divisor], &format!("{name}.scaled"), vec![]);
    let shift = g.constant(f32_tensor(&format!("{name}.shift"), &[], vec![PIXEL_SHIFT]));
    let out = g.node("Sub", &[&scaled, &shift], name, vec![]);
    Value::new(&out, x.dims.clone())
}

/// `Conv(3×3, stride s, no padding) → Relu`; the initializers are `{name}.weight` and
/// `{name}.bias`, the output `{name}.relu`.
pub fn conv_relu(
    g: &mut GraphBuilder,
    x: &Value,
    name: &str,
    conv: &Conv3x3,
) -> Result<Value, ExportError> {
    let [n, c, h, w] = x.dims[..] else {
        return Err(rank_error("Conv", x, 4));
    };
    let out_channels = conv.weight.size().first().copied().unwrap_or(0);
    let s = conv.stride;
    if s < 1 || h < 3 || w < 3 {
        return Err(ExportError::Graph(format!(
            "conv `{name}` (stride {s}) cannot run on {:?}",
            x.dims
        )));
    }
    let weight = g.constant(initializer(
        &format!("{name}.weight"),
        &conv.weight,
        &[out_channels, c, 3, 3],
    )?);
    let bias = g.constant(initializer(
        &format!("{name}.bias"),
        &conv.bias,
        &[out_channels],
    )?);
    let pre = g.node(
        "Conv",
        &[&x.name, &weight, &bias],
        name,
        vec![
            attr_ints("kernel_shape", &[3, 3]),
            attr_ints("strides", &[s, s]),
            attr_ints("pads", &[0, 0, 0, 0]),
            attr_ints("dilations", &[1, 1]),
            attr_int("group", 1),
        ],
    );
    let out = g.node("Relu", &[&pre], &format!("{name}.relu"), vec![]);
    Ok(Value::new(
        &out,
        vec![n, out_channels, (h - 3) / s + 1, (w - 3) / s + 1],
    ))
}

/// `Flatten(axis 1)`: `[N, C, H, W] → [N, C·H·W]` in C order, as the encoder's `reshape`.
pub fn flatten(g: &mut GraphBuilder, x: &Value, name: &str) -> Value {
    let out = g.node("Flatten", &[&x.name], name, vec![attr_int("axis", 1)]);
    let n = x.dims.first().copied().unwrap_or(1);
    Value::new(&out, vec![n, x.dims.iter().skip(1).product()])
}

/// `Gemm(x, W, b, transB = 1)`: PyTorch's `Linear` with its `[out, in]` weight as stored.
pub fn linear(
    g: &mut GraphBuilder,
    x: &Value,
    name: &str,
    layer: &Linear,
) -> Result<Value, ExportError> {
    let [n, k] = x.dims[..] else {
        return Err(rank_error("Gemm", x, 2));
    };
    let outputs = layer.weight.size().first().copied().unwrap_or(0);
    let weight = g.constant(initializer(
        &format!("{name}.weight"),
        &layer.weight,
        &[outputs, k],
    )?);
    let bias = g.constant(initializer(
        &format!("{name}.bias"),
        &layer.bias,
        &[outputs],
    )?);
    let out = g.node(
        "Gemm",
        &[&x.name, &weight, &bias],
        name,
        vec![
            attr_float("alpha", 1.0),
            attr_float("beta", 1.0),
            attr_int("transA", 0),
            attr_int("transB", 1),
        ],
    );
    Ok(Value::new(&out, vec![n, outputs]))
}

/// `LayerNormalization(axis −1, ε)` with the layer's scale and shift (opset 17's operator).
pub fn layer_norm(
    g: &mut GraphBuilder,
    x: &Value,
    name: &str,
    layer: &LayerNorm,
) -> Result<Value, ExportError> {
    let Some(&d) = x.dims.last() else {
        return Err(rank_error("LayerNormalization", x, 2));
    };
    let scale = g.constant(initializer(&format!("{name}.weight"), &layer.weight, &[d])?);
    let shift = g.constant(initializer(&format!("{name}.bias"), &layer.bias, &[d])?);
    let out = g.node(
        "LayerNormalization",
        &[&x.name, &scale, &shift],
        name,
        vec![
            attr_int("axis", -1),
            attr_float("epsilon", LAYER_NORM_EPS),
            attr_int("stash_type", 1),
        ],
    );
    Ok(Value::new(&out, x.dims.clone()))
}

/// `Relu`.
pub fn relu(g: &mut GraphBuilder, x: &Value, name: &str) -> Value {
    let out = g.node("Relu", &[&x.name], name, vec![]);
    Value::new(&out, x.dims.clone())
}

/// `Tanh`.
pub fn tanh(g: &mut GraphBuilder, x: &Value, name: &str) -> Value {
    let out = g.node("Tanh", &[&x.name], name, vec![]);
    Value::new(&out, x.dims.clone())
}
