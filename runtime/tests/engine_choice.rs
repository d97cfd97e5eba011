//! `auto` runs a graph natively when the native engine covers it, falls back to tract
//! (saying why) when it does not, and `native` refuses such a graph naming the operator.

mod common;

use common::onnx::*;
use runtime::{EngineChoice, EngineKind, LoadOptions, Policy, RuntimeError};
use tract_onnx::pb;
use tract_onnx::pb::tensor_proto::DataType;

/// `action = tanh(op(obs · Wᵀ))` for a state policy of 4 observations and 2 actions.
fn policy_with(op: pb::NodeProto, extra: Vec<pb::TensorProto>) -> pb::ModelProto {
    let mut consts = vec![f32_tensor("W", &[2, 4], vec![0.25; 8])];
    consts.extend(extra);
    model(
        vec![
            node("Gemm", &["obs", "W"], &["g"], vec![attr_int("transB", 1)]),
            op,
            node("Tanh", &["h"], &["action"], vec![]),
        ],
        consts,
        value_info("obs", DataType::Float, &[Some(1), Some(4)]),
        value_info("action", DataType::Float, &[Some(1), Some(2)]),
        None,
    )
}

fn load(m: &pb::ModelProto, name: &str, engine: EngineChoice) -> runtime::Result<Policy> {
    let dir = scratch("engine-choice");
    let opts = LoadOptions {
        engine,
        ..LoadOptions::default()
    };
    Policy::load_with(write(&dir, name, m), &opts)
}

#[test]
fn auto_runs_covered_graphs_natively() {
    let m = policy_with(node("Relu", &["g"], &["h"], vec![]), vec![]);
    let p = load(&m, "covered.onnx", EngineChoice::Auto).unwrap();
    assert_eq!(p.info().engine, EngineKind::Native);
    assert_eq!(p.info().native_unavailable, None);
}

#[test]
fn auto_falls_back_to_tract_and_says_why() {
    // Sin: an operator tract runs and the native engine does not cover.
    let m = policy_with(node("Sin", &["g"], &["h"], vec![]), vec![]);
    let mut p = load(&m, "sin.onnx", EngineChoice::Auto).unwrap();
    assert_eq!(p.info().engine, EngineKind::Tract);
    let why = p.info().native_unavailable.clone().unwrap();
    assert!(why.contains("Sin"), "{why}");
    let action = p.act(&[1.0f32, 2.0, 3.0, 4.0][..]).unwrap().to_vec();
    let want = (2.5f32).sin().tanh();
    assert!(action.iter().all(|a| (a - want).abs() < 1e-6), "{action:?}");

    // A covered operator in a form the native engine declines: broadcasting between two
    // computed tensors ([1, 2] + [2]).
    let mut m = policy_with(node("Add", &["g", "t"], &["h"], vec![]), vec![]);
    let graph = m.graph.as_mut().unwrap();
    graph
        .node
        .insert(1, node("Reshape", &["g", "shape"], &["t"], vec![]));
    graph
        .initializer
        .push(runtime::onnx_proto::i64_tensor("shape", &[1], vec![2]));
    let mut p = load(&m, "broadcast.onnx", EngineChoice::Auto).unwrap();
    assert_eq!(p.info().engine, EngineKind::Tract);
    let why = p.info().native_unavailable.clone().unwrap();
    assert!(why.contains("broadcasting"), "{why}");
    let action = p.act(&[1.0f32, 2.0, 3.0, 4.0][..]).unwrap().to_vec();
    assert!(
        action.iter().all(|a| (a - 5.0f32.tanh()).abs() < 1e-6),
        "{action:?}"
    );
}

#[test]
fn native_refuses_what_it_does_not_cover_naming_the_operator() {
    let m = policy_with(node("Sin", &["g"], &["h"], vec![]), vec![]);
    let err = load(&m, "sin-native.onnx", EngineChoice::Native).unwrap_err();
    assert!(matches!(err, RuntimeError::Prepare { .. }), "{err:?}");
    assert!(err.to_string().contains("Sin"), "{err}");
}
