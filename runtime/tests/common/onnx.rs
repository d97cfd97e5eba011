//! Builds small ONNX files with tract's protobuf types, for the load and contract tests.
#![allow(dead_code)]

use prost::Message;
use runtime::contract::{self, PolicyMetadata};
use std::path::{Path, PathBuf};
use tract_onnx::pb;
use tract_onnx::pb::tensor_proto::DataType;

pub fn value_info(name: &str, dt: DataType, dims: &[Option<i64>]) -> pb::ValueInfoProto {
    use pb::tensor_shape_proto::{dimension::Value, Dimension};
    pb::ValueInfoProto {
        name: name.into(),
        r#type: Some(pb::TypeProto {
            denotation: String::new(),
            value: Some(pb::type_proto::Value::TensorType(pb::type_proto::Tensor {
                elem_type: dt as i32,
                shape: Some(pb::TensorShapeProto {
                    dim: dims
                        .iter()
                        .map(|d| Dimension {
                            denotation: String::new(),
                            value: Some(match d {
                                Some(v) => Value::DimValue(*v),
                                None => Value::DimParam("N".into()),
                            }),
                        })
                        .collect(),
                }),
            })),
        }),
        doc_string: String::new(),
    }
}

pub fn tensor(name: &str, dims: &[i64], values: &[f32]) -> pb::TensorProto {
    pb::TensorProto {
        name: name.into(),
        dims: dims.to_vec(),
        data_type: DataType::Float as i32,
        float_data: values.to_vec(),
        ..Default::default()
    }
}

pub fn node(op: &str, inputs: &[&str], outputs: &[&str]) -> pb::NodeProto {
    pb::NodeProto {
        op_type: op.into(),
        name: format!("{op}_{}", outputs[0]),
        input: inputs.iter().map(|s| s.to_string()).collect(),
        output: outputs.iter().map(|s| s.to_string()).collect(),
        ..Default::default()
    }
}

pub fn attr_int(name: &str, v: i64) -> pb::AttributeProto {
    pb::AttributeProto {
        name: name.into(),
        r#type: pb::attribute_proto::AttributeType::Int as i32,
        i: v,
        ..Default::default()
    }
}

pub fn model(
    nodes: Vec<pb::NodeProto>,
    initializers: Vec<pb::TensorProto>,
    input: pb::ValueInfoProto,
    output: pb::ValueInfoProto,
    metadata: Option<&PolicyMetadata>,
) -> pb::ModelProto {
    pb::ModelProto {
        ir_version: contract::IR_VERSION,
        opset_import: vec![pb::OperatorSetIdProto {
            domain: String::new(),
            version: contract::OPSET,
        }],
        producer_name: "d3rq-tests".into(),
        graph: Some(pb::GraphProto {
            name: "policy".into(),
            node: nodes,
            initializer: initializers,
            input: vec![input],
            output: vec![output],
            ..Default::default()
        }),
        metadata_props: metadata
            .map(|m| {
                m.to_properties()
                    .into_iter()
                    .map(|(key, value)| pb::StringStringEntryProto { key, value })
                    .collect()
            })
            .unwrap_or_default(),
        ..Default::default()
    }
}

pub fn state_metadata(task: &str, s: usize, a: usize) -> PolicyMetadata {
    PolicyMetadata {
        task: task.into(),
        obs_kind: contract::ObsKind::State,
        obs_shape: vec![s],
        frame_stack: 1,
        action_repeat: 8,
        action_low: vec![-1.0; a],
        action_high: vec![1.0; a],
        frames_trained: 1000,
        last_eval_return: Some(123.5),
        version: contract::PROJECT_VERSION.into(),
    }
}

/// A state policy `action = tanh(obs · Wᵀ + b)` with W[a][s] = w, b = 0.1, under the contract.
pub fn state_policy(
    s: usize,
    a: usize,
    w: f32,
    meta: Option<&PolicyMetadata>,
    declared_s: usize,
) -> pb::ModelProto {
    linear_policy(s, a, w, meta, declared_s, true)
}

/// [`state_policy`], with the final Tanh or without.
pub fn linear_policy(
    s: usize,
    a: usize,
    w: f32,
    meta: Option<&PolicyMetadata>,
    declared_s: usize,
    tanh: bool,
) -> pb::ModelProto {
    let mut gemm = node(
        "Gemm",
        &["obs", "W", "B"],
        &[if tanh { "pre" } else { contract::OUTPUT_NAME }],
    );
    gemm.attribute.push(attr_int("transB", 1));
    let mut nodes = vec![gemm];
    if tanh {
        nodes.push(node("Tanh", &["pre"], &[contract::OUTPUT_NAME]));
    }
    model(
        nodes,
        vec![
            tensor("W", &[a as i64, s as i64], &vec![w; a * s]),
            tensor("B", &[a as i64], &vec![0.1; a]),
        ],
        value_info(
            contract::INPUT_NAME,
            DataType::Float,
            &[Some(1), Some(declared_s as i64)],
        ),
        value_info(
            contract::OUTPUT_NAME,
            DataType::Float,
            &[Some(1), Some(a as i64)],
        ),
        meta,
    )
}

/// A scratch directory for one test.
pub fn scratch(test: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("d3rq-runtime-{test}-{}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

pub fn write(dir: &Path, name: &str, m: &pb::ModelProto) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, m.encode_to_vec()).unwrap();
    p
}
