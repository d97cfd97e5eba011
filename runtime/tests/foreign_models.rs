//! The runtime runs ONNX it did not export: the reference models in ../shared/onnx-reference
//! (built with onnx's helpers, output `mu`, uint8 and float32 inputs) give onnxruntime's
//! stored outputs, on both engines.

mod common;

use runtime::{EngineChoice, EngineKind, LoadOptions, ObsKind, Policy};

const TOLERANCE: f32 = 1e-5;

fn check(engine: EngineChoice) {
    let refs = common::references();
    assert!(
        refs.len() >= 2,
        "the manifest lists the uint8 and float32 models"
    );
    for r in &refs {
        let opts = LoadOptions {
            engine,
            ..LoadOptions::default()
        };
        let mut policy = Policy::load_with(&r.model, &opts)
            .unwrap_or_else(|e| panic!("{}: {e}", r.model.display()));
        let info = policy.info().clone();
        assert_eq!(info.output_name, "mu");
        assert_eq!(info.action_dim, r.action_dim);
        assert_eq!(
            info.obs_kind,
            ObsKind::Pixels,
            "guessed from the rank-4 input"
        );
        assert!(info.metadata.is_none() && info.task.is_none());
        match engine {
            EngineChoice::Tract => assert_eq!(info.engine, EngineKind::Tract),
            _ => assert_eq!(
                info.engine,
                EngineKind::Native,
                "{:?}",
                info.native_unavailable
            ),
        }
        let mut worst = 0.0f32;
        for i in 0..r.obs_count {
            let action = policy.act(r.obs(i)).unwrap().to_vec();
            if !r.input_is_u8 {
                // Float models take the same pixels as floats.
                let floats: Vec<f32> = r.obs(i).iter().map(|&b| f32::from(b)).collect();
                assert_eq!(policy.act(&floats).unwrap(), &action[..]);
            }
            for (got, want) in action.iter().zip(r.expected(i)) {
                worst = worst.max((got - want).abs());
            }
        }
        assert!(
            worst <= TOLERANCE,
            "{} ({engine:?}): max |runtime − onnxruntime| = {worst:e} > {TOLERANCE:e}",
            r.model.display()
        );
    }
}

#[test]
fn native_engine_matches_onnxruntime() {
    check(EngineChoice::Native);
}

#[test]
fn tract_engine_matches_onnxruntime() {
    check(EngineChoice::Tract);
}

#[test]
fn a_foreign_model_takes_its_task_from_the_caller() {
    let r = &common::references()[0];
    let opts = LoadOptions {
        task: Some("walker_walk".into()),
        obs_kind: Some(ObsKind::Pixels),
        verify: false,
        ..LoadOptions::default()
    };
    let policy = Policy::load_with(&r.model, &opts).unwrap();
    assert_eq!(policy.info().task.as_deref(), Some("walker_walk"));
}

#[test]
fn a_foreign_pixel_model_is_refused_as_a_state_policy() {
    let r = &common::references()[0];
    let opts = LoadOptions {
        obs_kind: Some(ObsKind::State),
        verify: false,
        ..LoadOptions::default()
    };
    let err = Policy::load_with(&r.model, &opts).unwrap_err().to_string();
    assert!(
        err.contains("state observations need an input of rank 2"),
        "{err}"
    );
}

#[test]
fn policies_share_one_model_across_threads() {
    let r = &common::references()[0];
    let policy = Policy::load(&r.model).unwrap();
    let model = policy.model().clone();
    let results: Vec<Vec<f32>> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..2)
            .map(|t| {
                let model = model.clone();
                let obs = r.obs(t).to_vec();
                s.spawn(move || {
                    let mut p = model.policy().unwrap();
                    let mut last = Vec::new();
                    for _ in 0..3 {
                        last = p.act(&obs).unwrap().to_vec();
                    }
                    last
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    for (t, got) in results.iter().enumerate() {
        for (g, w) in got.iter().zip(r.expected(t)) {
            assert!((g - w).abs() <= TOLERANCE, "thread {t}: {g} vs {w}");
        }
    }
}
