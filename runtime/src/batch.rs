//! Binding a graph's symbolic batch dimension to the batch the runtime runs.
//!
//! Exporters declare a dynamic batch as a named dimension (`batch`, `s0`, `N`, …) on the
//! input, the output and, for PyTorch's dynamo exporter, on every intermediate value info.
//! tract cannot unify such a symbol with the fixed input shape it is given (`Impossible to
//! unify Sym(batch) with Val(1)`), so before either engine sees the graph the batch symbol
//! is replaced by the number everywhere it is declared. Other symbols in value infos (a
//! dimension the exporter could not name, `32*batch`, …) are only hints: they are dropped
//! and the engines infer those dimensions from the graph. A symbolic input dimension other
//! than the batch cannot be inferred, and is refused.

use tract_onnx::pb;
use tract_onnx::pb::tensor_shape_proto::dimension::Value as Dim;
use tract_onnx::pb::type_proto::Value as TypeValue;

/// Replaces the symbolic batch dimension of `input` (its first dimension, when symbolic or
/// absent) by `batch` in the graph's inputs, outputs and value infos; drops every other
/// symbolic dimension of outputs and value infos (also when the batch is fixed). Returns the symbol's name when the batch
/// was symbolic (`Some("")` for a dimension declared without a name), `None` when fixed.
/// Errors, naming the input and the dimension, when another input dimension is symbolic.
pub fn bind_batch(
    graph: &mut pb::GraphProto,
    input: &str,
    batch: usize,
) -> Result<Option<String>, String> {
    let Some(info) = graph.input.iter().find(|i| i.name == input) else {
        return Err(format!("the graph has no input `{input}`"));
    };
    let dims = dims_of(info).map(|d| d.to_vec()).unwrap_or_default();
    for (i, d) in dims.iter().enumerate().skip(1) {
        if !matches!(d.value, Some(Dim::DimValue(_))) {
            return Err(format!(
                "input `{input}` has a symbolic dimension {i} ({}); only the batch dimension \
                 (0) may be symbolic: export the model with that dimension fixed",
                describe(d)
            ));
        }
    }
    let symbol = match dims.first().map(|d| &d.value) {
        Some(Some(Dim::DimValue(_))) | None => None,
        Some(Some(Dim::DimParam(name))) => Some(name.clone()),
        Some(None) => Some(String::new()),
    };
    let batch = i64::try_from(batch).map_err(|_| format!("batch {batch} is too large"))?;
    if symbol.is_some() {
        for v in graph.input.iter_mut().filter(|i| i.name == input) {
            if let Some(first) = dims_of_mut(v).and_then(|d| d.first_mut()) {
                first.value = Some(Dim::DimValue(batch));
            }
        }
    }
    let named = symbol.as_deref().filter(|s| !s.is_empty());
    let bind = |v: &mut pb::ValueInfoProto| {
        for d in dims_of_mut(v).into_iter().flatten() {
            if let Some(Dim::DimParam(name)) = &d.value {
                d.value = (Some(name.as_str()) == named).then_some(Dim::DimValue(batch));
            }
        }
    };
    graph.output.iter_mut().for_each(bind);
    graph.value_info.iter_mut().for_each(bind);
    Ok(symbol)
}

fn describe(d: &pb::tensor_shape_proto::Dimension) -> String {
    match &d.value {
        Some(Dim::DimParam(name)) => format!("`{name}`"),
        _ => "unnamed".to_string(),
    }
}

fn dims_of(v: &pb::ValueInfoProto) -> Option<&[pb::tensor_shape_proto::Dimension]> {
    let TypeValue::TensorType(t) = v.r#type.as_ref()?.value.as_ref()?;
    Some(&t.shape.as_ref()?.dim)
}

fn dims_of_mut(v: &mut pb::ValueInfoProto) -> Option<&mut Vec<pb::tensor_shape_proto::Dimension>> {
    let TypeValue::TensorType(t) = v.r#type.as_mut()?.value.as_mut()?;
    Some(&mut t.shape.as_mut()?.dim)
}

#[cfg(test)]
mod tests {
    use super::*;
    use pb::tensor_shape_proto::Dimension;

    fn value(name: &str, dims: &[Option<Dim>]) -> pb::ValueInfoProto {
        pb::ValueInfoProto {
            name: name.into(),
            r#type: Some(pb::TypeProto {
                value: Some(TypeValue::TensorType(pb::type_proto::Tensor {
                    elem_type: 1,
                    shape: Some(pb::TensorShapeProto {
                        dim: dims
                            .iter()
                            .map(|d| Dimension {
                                value: d.clone(),
                                ..Dimension::default()
                            })
                            .collect(),
                    }),
                })),
                ..pb::TypeProto::default()
            }),
            ..pb::ValueInfoProto::default()
        }
    }

    fn p(s: &str) -> Option<Dim> {
        Some(Dim::DimParam(s.into()))
    }
    fn v(n: i64) -> Option<Dim> {
        Some(Dim::DimValue(n))
    }

    fn values(v: &pb::ValueInfoProto) -> Vec<Option<Dim>> {
        dims_of(v)
            .unwrap()
            .iter()
            .map(|d| d.value.clone())
            .collect()
    }

    #[test]
    fn the_batch_symbol_is_bound_everywhere_and_other_symbols_dropped() {
        let mut g = pb::GraphProto {
            input: vec![value("obs", &[p("batch"), v(9), v(84), v(84)])],
            output: vec![value("mu", &[p("batch"), v(6)])],
            value_info: vec![
                value("h", &[p("batch"), v(39200)]),
                value("k", &[p("32*batch"), p("s1")]),
            ],
            ..pb::GraphProto::default()
        };
        assert_eq!(
            bind_batch(&mut g, "obs", 4).unwrap().as_deref(),
            Some("batch")
        );
        assert_eq!(values(&g.input[0]), vec![v(4), v(9), v(84), v(84)]);
        assert_eq!(values(&g.output[0]), vec![v(4), v(6)]);
        assert_eq!(values(&g.value_info[0]), vec![v(4), v(39200)]);
        assert_eq!(values(&g.value_info[1]), vec![None, None]);
    }

    #[test]
    fn a_fixed_batch_is_kept_and_an_unnamed_one_bound() {
        let mut g = pb::GraphProto {
            input: vec![value("obs", &[v(1), v(5)])],
            output: vec![value("mu", &[p("N"), v(1)])],
            ..pb::GraphProto::default()
        };
        assert_eq!(bind_batch(&mut g, "obs", 1).unwrap(), None);
        assert_eq!(values(&g.input[0]), vec![v(1), v(5)]);
        assert_eq!(values(&g.output[0]), vec![None, v(1)]);

        let mut g = pb::GraphProto {
            input: vec![value("obs", &[None, v(5)])],
            output: vec![value("mu", &[p("N"), v(1)])],
            ..pb::GraphProto::default()
        };
        assert_eq!(bind_batch(&mut g, "obs", 2).unwrap().as_deref(), Some(""));
        assert_eq!(values(&g.input[0]), vec![v(2), v(5)]);
        assert_eq!(values(&g.output[0]), vec![None, v(1)]);
    }

    #[test]
    fn another_symbolic_input_dimension_is_refused_by_name() {
        let mut g = pb::GraphProto {
            input: vec![value("obs", &[p("batch"), v(9), p("height"), v(84)])],
            ..pb::GraphProto::default()
        };
        let e = bind_batch(&mut g, "obs", 1).unwrap_err();
        assert!(
            e.contains("`obs`") && e.contains("dimension 2") && e.contains("`height`"),
            "{e}"
        );
    }
}
