//! Constants: initializers and `Constant` nodes, loaded through tract's tensor reader.

use super::attrs::attr;
use super::values::{Const, Val};
use super::{unsupported, Compiler, Unsupported, R};
use std::sync::Arc;
use tract_onnx::pb;
use tract_onnx::prelude::{DatumType, Tensor};

impl Compiler {
    /// The value of constant `name`, an initializer or the output of a `Constant` node
    /// among `nodes` (before those are compiled: for patterns recognised ahead).
    pub(super) fn constant_value(&self, name: &str, nodes: &[pb::NodeProto]) -> Option<Const> {
        if let Some(Val::Const(k)) = self.vals.get(name) {
            return Some(k.clone());
        }
        let n = nodes.iter().find(|n| {
            n.op_type == "Constant" && n.output.first().map(String::as_str) == Some(name)
        })?;
        constant_node(n).ok()
    }
}

/// `Constant`: its value becomes a compile-time constant (no step).
pub(super) fn constant(c: &mut Compiler, n: &pb::NodeProto, out: &str) -> R<()> {
    let k = constant_node(n)?;
    c.set(out, Val::Const(k));
    Ok(())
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

pub(super) fn load_const(t: &pb::TensorProto, model_dir: Option<&str>) -> R<Const> {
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
