//! Builds small ONNX files with tract's protobuf types, for the load and contract tests.
#![allow(dead_code)]

use prost::Message;
use runtime::contract::{self, PolicyMetadata};
use runtime::onnx_proto;
pub use runtime::onnx_proto::{attr_int, f32_tensor, node, value_info_symbolic as value_info};
use std::path::{Path, PathBuf};
use tract_onnx::pb;
use tract_onnx::pb::tensor_proto::DataType;

/// A model under the contract's opset, with `metadata` as its properties.
pub fn model(
    nodes: Vec<pb::NodeProto>,
    initializers: Vec<pb::TensorProto>,
    input: pb::ValueInfoProto,
    output: pb::ValueInfoProto,
    metadata: Option<&PolicyMetadata>,
) -> pb::ModelProto {
    let mut m = onnx_proto::model(contract::OPSET, nodes, initializers, input, output);
    m.producer_name = "d3rq-tests".into();
    m.metadata_props = metadata
        .map(|m| {
            m.to_properties()
                .into_iter()
                .map(|(key, value)| pb::StringStringEntryProto { key, value })
                .collect()
        })
        .unwrap_or_default();
    m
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
    let gemm = node(
        "Gemm",
        &["obs", "W", "B"],
        &[if tanh { "pre" } else { contract::OUTPUT_NAME }],
        vec![attr_int("transB", 1)],
    );
    let mut nodes = vec![gemm];
    if tanh {
        nodes.push(node("Tanh", &["pre"], &[contract::OUTPUT_NAME], vec![]));
    }
    model(
        nodes,
        vec![
            f32_tensor("W", &[a as i64, s as i64], vec![w; a * s]),
            f32_tensor("B", &[a as i64], vec![0.1; a]),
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

pub use fuzzkit::scratch::Scratch;

/// A fresh scratch directory for one test (`fuzzkit::scratch`): removed when it passes, kept
/// when it fails.
pub fn scratch(test: &str) -> Scratch {
    fuzzkit::scratch::scratch("runtime", test)
}

pub fn write(dir: &Path, name: &str, m: &pb::ModelProto) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, m.encode_to_vec()).unwrap();
    p
}
