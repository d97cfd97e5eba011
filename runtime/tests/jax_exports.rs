//! ONNX policies as jax2onnx 0.17 writes them from Flax NNX modules: DrQ-v2's encoder and actor
//! written in JAX at reduced widths, channels last (a uint8 `[B, 84, 84, 9]` pixel input, cast
//! and scaled inside the graph, so the Convs sit between two Transposes), LayerNorm decomposed
//! into ReduceMean/Sub/Mul/Max/Sqrt/Div, opset 23, a symbolic batch `B`; and a `[B, 24]` state
//! actor. Every fixture runs on the native engine and on tract, at batch 1 and 4, and matches
//! onnxruntime's outputs. The fixtures and their outputs come from
//! `runtime/bench/jax_fixtures.sh` (which runs `runtime/bench/jax_fixtures.py`; see its
//! docstring); `fixtures/jax/manifest.json` lists them.

use runtime::{EngineChoice, EngineKind, LoadOptions, Obs, ObsKind, Policy};
use std::path::{Path, PathBuf};

const TOLERANCE: f32 = 1e-4;

struct Fixture {
    name: String,
    model: PathBuf,
    input_shape: Vec<usize>,
    input_is_u8: bool,
    obs_kind: ObsKind,
    /// Observations as read: uint8 pixels or f32 state, one after another.
    bytes: Vec<u8>,
    floats: Vec<f32>,
    count: usize,
    action_dim: usize,
    expected: Vec<f32>,
    expected_batch4: Vec<f32>,
}

fn f32s(path: &Path) -> Vec<f32> {
    std::fs::read(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect()
}

fn fixtures() -> Vec<Fixture> {
    let d = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/jax");
    let text = std::fs::read_to_string(d.join("manifest.json")).expect("manifest.json");
    let manifest: serde_json::Value = serde_json::from_str(&text).expect("manifest parses");
    manifest
        .as_array()
        .expect("a list")
        .iter()
        .map(|m| {
            let s = |k: &str| m[k].as_str().unwrap_or_else(|| panic!("{k}")).to_string();
            assert_eq!(s("batch"), "dynamic", "jax2onnx exports a symbolic batch");
            let shape: Vec<usize> = m["observations_shape"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_u64().unwrap() as usize)
                .collect();
            let obs_kind = if s("obs_kind") == "pixels" {
                ObsKind::Pixels
            } else {
                ObsKind::State
            };
            let obs_path = d.join(s("observations"));
            let (bytes, floats) = match obs_kind {
                ObsKind::Pixels => (std::fs::read(&obs_path).unwrap(), Vec::new()),
                ObsKind::State => (Vec::new(), f32s(&obs_path)),
            };
            Fixture {
                name: s("name"),
                model: d.join(s("model")),
                input_shape: shape[1..].to_vec(),
                input_is_u8: s("input_dtype") == "uint8",
                obs_kind,
                bytes,
                floats,
                count: shape[0],
                action_dim: m["action_dim"].as_u64().unwrap() as usize,
                expected: f32s(&d.join(s("expected"))),
                expected_batch4: f32s(&d.join(s("expected_batch4"))),
            }
        })
        .collect()
}

impl Fixture {
    /// Observations `first..first + n`, as the model takes them.
    fn obs(&self, first: usize, n: usize) -> Obs<'_> {
        match (self.obs_kind, self.input_is_u8) {
            (ObsKind::Pixels, true) => {
                let per = self.bytes.len() / self.count;
                Obs::U8(&self.bytes[first * per..(first + n) * per])
            }
            (ObsKind::State, false) => {
                let per = self.floats.len() / self.count;
                Obs::F32(&self.floats[first * per..(first + n) * per])
            }
            _ => panic!("{}: no such fixture kind", self.name),
        }
    }
}

fn check(engine: EngineChoice) {
    let all = fixtures();
    assert_eq!(all.len(), 2, "uint8 NHWC pixels and state");
    for f in &all {
        for (batch, want) in [(1, &f.expected), (4, &f.expected_batch4)] {
            let opts = LoadOptions {
                engine,
                batch,
                ..LoadOptions::default()
            };
            let mut policy = Policy::load_with(&f.model, &opts)
                .unwrap_or_else(|e| panic!("{} ({engine:?}, batch {batch}): {e}", f.name));
            let info = policy.info().clone();
            let want_engine = match engine {
                EngineChoice::Tract => EngineKind::Tract,
                _ => EngineKind::Native,
            };
            assert_eq!(
                info.engine, want_engine,
                "{}: {:?}",
                f.name, info.native_unavailable
            );
            assert_eq!(
                info.obs_kind, f.obs_kind,
                "{}: guessed from the input rank",
                f.name
            );
            let mut shape = vec![batch];
            shape.extend(&f.input_shape);
            assert_eq!(info.input_shape, shape, "{}: the declared layout", f.name);
            assert_eq!(
                (info.batch, info.action_dim),
                (batch, f.action_dim),
                "{}",
                f.name
            );
            assert_eq!(info.batch_symbol.as_deref(), Some("B"), "{}", f.name);
            let mut worst = 0.0f32;
            for first in (0..f.count).step_by(batch) {
                let action = policy.act(f.obs(first, batch)).unwrap().to_vec();
                assert_eq!(action.len(), batch * f.action_dim, "{}", f.name);
                let want = &want[first * f.action_dim..(first + batch) * f.action_dim];
                for (a, w) in action.iter().zip(want) {
                    worst = worst.max((a - w).abs());
                }
            }
            assert!(
                worst <= TOLERANCE,
                "{} ({engine:?}, batch {batch}): max |runtime − onnxruntime| = {worst:e}",
                f.name
            );
        }
    }
}

#[test]
fn every_jax_fixture_runs_on_the_native_engine_and_matches_onnxruntime() {
    check(EngineChoice::Native);
}

#[test]
fn every_jax_fixture_runs_on_tract_and_matches_onnxruntime() {
    check(EngineChoice::Tract);
}
