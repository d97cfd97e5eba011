//! `Policy::load` refuses what it cannot run with an error that names the problem, and
//! `act` refuses bad observations and non-finite actions.

mod common;

use common::onnx::*;
use runtime::{EngineChoice, LoadOptions, ObsKind, Policy, RuntimeError};

#[test]
fn a_missing_file_is_an_io_error_naming_the_path() {
    let err = Policy::load("/nonexistent/dir/walker.onnx").unwrap_err();
    assert!(matches!(err, RuntimeError::Io { .. }), "{err:?}");
    assert!(
        err.to_string().contains("/nonexistent/dir/walker.onnx"),
        "{err}"
    );
}

#[test]
fn truncated_empty_and_non_onnx_files_are_refused() {
    let dir = scratch("truncated");
    let reference = &common::references()[0];
    let bytes = std::fs::read(&reference.model).unwrap();
    for (name, content) in [
        ("half.onnx", bytes[..bytes.len() / 2].to_vec()),
        ("head.onnx", bytes[..100].to_vec()),
        ("empty.onnx", Vec::new()),
        (
            "text.onnx",
            b"this is not a model, it is a text file\n".to_vec(),
        ),
    ] {
        let p = dir.join(name);
        std::fs::write(&p, content).unwrap();
        let err = Policy::load(&p).unwrap_err();
        assert!(
            matches!(err, RuntimeError::NotOnnx { .. }),
            "{name}: {err:?}"
        );
        let msg = err.to_string();
        assert!(
            msg.contains(name) && msg.contains("truncated"),
            "{name}: {msg}"
        );
    }
}

#[test]
fn an_unsupported_operator_is_named() {
    let dir = scratch("unsupported");
    let m = model(
        vec![node("FancyActivation", &["obs"], &["action"], vec![])],
        vec![],
        value_info(
            "obs",
            tract_onnx::pb::tensor_proto::DataType::Float,
            &[Some(1), Some(4)],
        ),
        value_info(
            "action",
            tract_onnx::pb::tensor_proto::DataType::Float,
            &[Some(1), Some(4)],
        ),
        None,
    );
    let err = Policy::load(write(&dir, "fancy.onnx", &m)).unwrap_err();
    assert!(
        matches!(err, RuntimeError::UnsupportedOperator { ref op, .. } if op == "FancyActivation"),
        "{err:?}"
    );
    assert!(err.to_string().contains("FancyActivation"), "{err}");
}

/// Graphs on which tract 0.23 panics instead of returning an error (found by the ONNX fuzz
/// target) are refused with an error; the caller never sees the panic.
#[test]
fn graphs_that_make_tract_panic_are_refused() {
    use tract_onnx::pb::tensor_proto::DataType;
    let dir = scratch("tract-panics");
    let io = |name: &str| value_info(name, DataType::Float, &[Some(1), Some(4)]);
    let cases = [
        // Flatten's shape inference slices the input's shape at `axis` unchecked.
        (
            "flatten_axis.onnx",
            vec![node(
                "Flatten",
                &["obs"],
                &["action"],
                vec![attr_int("axis", 1 << 32)],
            )],
        ),
        // MatMul's shape inference indexes the second operand's rank unchecked.
        (
            "matmul_rank.onnx",
            vec![node("MatMul", &["obs", "w"], &["action"], vec![])],
        ),
    ];
    for (name, nodes) in cases {
        let w = runtime::onnx_proto::f32_tensor("w", &[], vec![1.0]);
        let m = model(nodes, vec![w], io("obs"), io("action"), None);
        let err = Policy::load_with(
            write(&dir, name, &m),
            &LoadOptions {
                engine: EngineChoice::Tract,
                ..LoadOptions::default()
            },
        )
        .unwrap_err();
        assert!(
            matches!(err, RuntimeError::Prepare { .. }),
            "{name}: {err:?}"
        );
        assert!(
            err.to_string().contains("the graph is malformed"),
            "{name}: {err}"
        );
    }
}

#[test]
fn a_policy_for_another_task_is_refused() {
    let dir = scratch("task");
    let meta = state_metadata("walker_walk", 24, 6);
    let p = write(
        &dir,
        "walker.onnx",
        &state_policy(24, 6, 0.01, Some(&meta), 24),
    );
    let err = Policy::load_for_task(&p, "cartpole_swingup").unwrap_err();
    assert!(
        matches!(err, RuntimeError::TaskMismatch { ref expected, ref found, .. } if expected == "cartpole_swingup" && found == "walker_walk"),
        "{err:?}"
    );
    assert!(err.to_string().contains("walker_walk"));
    let ok = Policy::load_for_task(&p, "walker_walk").unwrap();
    assert_eq!(ok.info().metadata.as_ref().unwrap(), &meta);
    assert_eq!(ok.info().obs_kind, ObsKind::State);
}

#[test]
fn an_input_shape_that_contradicts_the_metadata_is_refused() {
    let dir = scratch("shape");
    let meta = state_metadata("cartpole_swingup", 5, 1);
    let p = write(
        &dir,
        "bad_shape.onnx",
        &state_policy(6, 1, 0.01, Some(&meta), 6),
    );
    let err = Policy::load(&p).unwrap_err();
    assert!(matches!(err, RuntimeError::BadSignature { .. }), "{err:?}");
    let msg = err.to_string();
    assert!(
        msg.contains("input shape") && msg.contains("[1, 6]") && msg.contains("[1, 5]"),
        "{msg}"
    );
}

#[test]
fn a_wrong_input_shape_for_a_pixel_policy_is_refused() {
    let dir = scratch("pixels");
    let mut meta = state_metadata("walker_walk", 5, 1);
    meta.obs_kind = ObsKind::Pixels;
    meta.obs_shape = vec![9, 84, 84];
    meta.frame_stack = 3;
    // A state-shaped graph claiming to be a pixel policy.
    let p = write(
        &dir,
        "wrong.onnx",
        &state_policy(5, 1, 0.01, Some(&meta), 5),
    );
    let err = Policy::load(&p).unwrap_err().to_string();
    assert!(err.contains("u8") || err.contains("input"), "{err}");
}

#[test]
fn observations_of_the_wrong_size_type_or_value_are_refused() {
    let dir = scratch("obs");
    let meta = state_metadata("cartpole_swingup", 5, 1);
    let p = write(
        &dir,
        "cartpole.onnx",
        &state_policy(5, 1, 0.5, Some(&meta), 5),
    );
    let mut policy = Policy::load(&p).unwrap();
    let a = policy.act(&[0.1f32, 0.2, 0.3, 0.4, 0.5]).unwrap()[0];
    assert!((a - (0.5f32 * 1.5 + 0.1).tanh()).abs() < 1e-6, "{a}");
    let err = policy.act(&[0.0f32; 4]).unwrap_err();
    assert!(
        matches!(
            err,
            RuntimeError::ObservationSize {
                expected: 5,
                got: 4,
                ..
            }
        ),
        "{err:?}"
    );
    let err = policy.act(&[0.0, f32::NAN, 0.0, 0.0, 0.0]).unwrap_err();
    assert!(
        matches!(err, RuntimeError::NonFiniteObservation { index: 1, .. }),
        "{err:?}"
    );
    // Bytes are accepted by float models (as the `infer` command feeds them).
    assert!(policy.act(&[1u8, 2, 3, 4, 5]).is_ok());
}

#[test]
fn a_non_finite_action_is_an_error() {
    let dir = scratch("nan");
    // No Tanh here: tract's fast tanh clamps a NaN to ±1, which would hide it from the
    // tract engine (the native engine keeps it, see `nan_through_tanh_is_caught_natively`).
    let p = write(
        &dir,
        "nan.onnx",
        &linear_policy(3, 2, f32::NAN, None, 3, false),
    );
    for engine in [EngineChoice::Native, EngineChoice::Tract] {
        let opts = LoadOptions {
            engine,
            ..LoadOptions::default()
        };
        let mut policy = Policy::load_with(&p, &opts).unwrap();
        let err = policy.act(&[1.0f32, 2.0, 3.0]).unwrap_err();
        assert!(
            matches!(err, RuntimeError::NonFiniteAction { index: 0, .. }),
            "{engine:?}: {err:?}"
        );
        assert!(err.to_string().contains("non-finite"));
    }
}

#[test]
fn nan_through_tanh_is_caught_natively() {
    let dir = scratch("nan_tanh");
    let p = write(
        &dir,
        "nan_tanh.onnx",
        &state_policy(3, 2, f32::NAN, None, 3),
    );
    // The load-time cross-check sees tract disagree (it turns the NaN into -1) and says so.
    let err = Policy::load(&p).unwrap_err().to_string();
    assert!(err.contains("disagrees with tract"), "{err}");
    let opts = LoadOptions {
        engine: EngineChoice::Native,
        verify: false,
        ..LoadOptions::default()
    };
    let mut policy = Policy::load_with(&p, &opts).unwrap();
    let err = policy.act(&[1.0f32, 2.0, 3.0]).unwrap_err();
    assert!(
        matches!(err, RuntimeError::NonFiniteAction { index: 0, .. }),
        "{err:?}"
    );
    assert!(err.to_string().contains("non-finite"));
}

#[test]
fn a_foreign_state_model_needs_no_metadata() {
    let dir = scratch("foreign_state");
    let p = write(&dir, "mlp.onnx", &state_policy(4, 2, 0.25, None, 4));
    let policy = Policy::load(&p).unwrap();
    assert_eq!(policy.info().obs_kind, ObsKind::State);
    assert_eq!(policy.info().action_dim, 2);
    assert_eq!(policy.info().engine, runtime::EngineKind::Native);
    assert!(policy.info().task.is_none());
}

#[test]
fn a_huge_declared_input_is_refused_before_allocating() {
    // Found by hand: `f32[1, 4000000000000]` aborted the process (`memory allocation of
    // 16000000000000 bytes failed`), as did uint8 pixels of 9×200000×200000.
    let dir = scratch("huge-input");
    let f32 = tract_onnx::pb::tensor_proto::DataType::Float;
    let u8 = tract_onnx::pb::tensor_proto::DataType::Uint8;
    let cases = [
        (
            "state.onnx",
            model(
                vec![node("Relu", &["obs"], &["action"], vec![])],
                vec![],
                value_info("obs", f32, &[Some(1), Some(4_000_000_000_000)]),
                value_info("action", f32, &[Some(1), Some(4_000_000_000_000)]),
                None,
            ),
        ),
        (
            "pixels.onnx",
            model(
                vec![
                    node("Cast", &["obs"], &["f"], vec![attr_int("to", f32 as i64)]),
                    node("Relu", &["f"], &["action"], vec![]),
                ],
                vec![],
                value_info("obs", u8, &[Some(1), Some(9), Some(200_000), Some(200_000)]),
                value_info("action", f32, &[Some(1), Some(6)]),
                None,
            ),
        ),
        (
            "overflow.onnx",
            model(
                vec![node("Relu", &["obs"], &["action"], vec![])],
                vec![],
                value_info(
                    "obs",
                    f32,
                    &[Some(1), Some(1 << 40), Some(1 << 40), Some(1 << 40)],
                ),
                value_info("action", f32, &[Some(1), Some(6)]),
                None,
            ),
        ),
    ];
    for (name, m) in cases {
        let path = write(&dir, name, &m);
        for engine in [EngineChoice::Auto, EngineChoice::Tract] {
            let opts = LoadOptions {
                engine,
                ..LoadOptions::default()
            };
            let err = Policy::load_with(&path, &opts).unwrap_err().to_string();
            assert!(
                err.contains("limit") && err.contains("obs"),
                "{name}: {err}"
            );
        }
    }
}

#[test]
fn a_graph_whose_intermediate_tensor_is_huge_is_refused_on_both_engines() {
    // A 1×4 state expanded by a constant of 2^27 elements: small to declare, 512 MiB to run.
    let dir = scratch("huge-intermediate");
    let f32 = tract_onnx::pb::tensor_proto::DataType::Float;
    let shape = tract_onnx::pb::TensorProto {
        name: "shape".into(),
        dims: vec![2],
        data_type: tract_onnx::pb::tensor_proto::DataType::Int64 as i32,
        int64_data: vec![1 << 25, 4],
        ..Default::default()
    };
    let m = model(
        vec![
            node("Expand", &["obs", "shape"], &["big"], vec![]),
            node(
                "ReduceSum",
                &["big"],
                &["action"],
                vec![attr_int("keepdims", 1)],
            ),
        ],
        vec![shape],
        value_info("obs", f32, &[Some(1), Some(4)]),
        value_info("action", f32, &[Some(1), Some(1)]),
        None,
    );
    let path = write(&dir, "expand.onnx", &m);
    let err = Policy::load(&path).unwrap_err().to_string();
    assert!(err.contains("limit"), "{err}");
}

#[test]
fn a_policy_in_memory_loads_as_its_file_does_and_bad_bytes_are_named() {
    // What an actor receives from a learner: the exported file's bytes, never on disk.
    let model = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../models/cartpole_swingup_state.onnx");
    let bytes = std::fs::read(&model).unwrap();
    let mut from_file = Policy::load(&model).unwrap();
    let mut from_bytes =
        Policy::load_bytes(&bytes, "policy version 7", &LoadOptions::default()).unwrap();
    assert_eq!(from_bytes.info().engine, from_file.info().engine);
    assert_eq!(
        from_bytes.info().path,
        std::path::PathBuf::from("policy version 7")
    );
    let obs: Vec<f32> = (0..5).map(|i| 0.1 * i as f32 - 0.2).collect();
    let a = from_file.act(obs.as_slice()).unwrap().to_vec();
    assert_eq!(from_bytes.act(obs.as_slice()).unwrap(), a.as_slice());
    let err = Policy::load_bytes(
        &bytes[..bytes.len() / 2],
        "policy version 8",
        &LoadOptions::default(),
    )
    .unwrap_err();
    assert!(matches!(err, RuntimeError::NotOnnx { .. }), "{err:?}");
    assert!(err.to_string().contains("policy version 8"), "{err}");
}
