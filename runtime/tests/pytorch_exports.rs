//! ONNX policies as PyTorch 2.11's own exporters write them (dynamo and TorchScript, fixed and
//! dynamic batch, uint8 and float32 pixels and state, weights inline and in an external
//! `.onnx.data` file), from DrQ-v2's own networks at reduced widths: every fixture runs on the
//! native engine with nothing left to tract, and on tract, at batch 1 and (dynamic batch) 4,
//! and matches onnxruntime's outputs. The fixtures and their outputs come from
//! `runtime/bench/pytorch_fixtures.py` (see its docstring); `fixtures/pytorch/manifest.json`
//! lists them.

use runtime::{EngineChoice, EngineKind, LoadOptions, Obs, ObsKind, Policy};
use std::path::{Path, PathBuf};

const TOLERANCE: f32 = 1e-4;

fn dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/pytorch")
}

struct Fixture {
    name: String,
    model: PathBuf,
    exporter: String,
    kind: String,
    dynamic: bool,
    input_is_u8: bool,
    obs_kind: ObsKind,
    /// Observations as read: uint8 pixels or f32 state, one after another.
    bytes: Vec<u8>,
    floats: Vec<f32>,
    count: usize,
    action_dim: usize,
    expected: Vec<f32>,
    expected_batch4: Option<Vec<f32>>,
}

fn f32s(path: &Path) -> Vec<f32> {
    std::fs::read(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect()
}

fn fixtures() -> Vec<Fixture> {
    let d = dir();
    let text = std::fs::read_to_string(d.join("manifest.json")).expect("manifest.json");
    let manifest: serde_json::Value = serde_json::from_str(&text).expect("manifest parses");
    manifest
        .as_array()
        .expect("a list")
        .iter()
        .map(|m| {
            let s = |k: &str| m[k].as_str().unwrap_or_else(|| panic!("{k}")).to_string();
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
            let name = s("name");
            Fixture {
                kind: name.splitn(3, '_').nth(2).unwrap().replace("_external", ""),
                model: d.join(s("model")),
                exporter: s("exporter"),
                dynamic: s("batch") == "dynamic",
                input_is_u8: s("input_dtype") == "uint8",
                obs_kind,
                bytes,
                floats,
                count: shape[0],
                action_dim: m["action_dim"].as_u64().unwrap() as usize,
                expected: f32s(&d.join(s("expected"))),
                expected_batch4: m["expected_batch4"].as_str().map(|f| f32s(&d.join(f))),
                name,
            }
        })
        .collect()
}

impl Fixture {
    /// Observations `first..first + n`, as the model takes them (pixels as bytes for a uint8
    /// model and as floats for a float one).
    fn obs<'a>(&'a self, first: usize, n: usize, pixels_as_floats: &'a mut Vec<f32>) -> Obs<'a> {
        let per = match self.obs_kind {
            ObsKind::Pixels => self.bytes.len() / self.count,
            ObsKind::State => self.floats.len() / self.count,
        };
        let range = first * per..(first + n) * per;
        match (self.obs_kind, self.input_is_u8) {
            (ObsKind::State, _) => Obs::F32(&self.floats[range]),
            (ObsKind::Pixels, true) => Obs::U8(&self.bytes[range]),
            (ObsKind::Pixels, false) => {
                *pixels_as_floats = self.bytes[range].iter().map(|&b| f32::from(b)).collect();
                Obs::F32(pixels_as_floats)
            }
        }
    }
}

fn load(f: &Fixture, engine: EngineChoice, batch: usize) -> Policy {
    let opts = LoadOptions {
        engine,
        batch,
        ..LoadOptions::default()
    };
    Policy::load_with(&f.model, &opts)
        .unwrap_or_else(|e| panic!("{} ({engine:?}, batch {batch}): {e}", f.name))
}

/// Runs every observation through `policy` in calls of `batch`, returning the largest
/// difference from `want`.
fn worst_gap(f: &Fixture, policy: &mut Policy, batch: usize, want: &[f32]) -> f32 {
    let mut scratch = Vec::new();
    let mut worst = 0.0f32;
    for first in (0..f.count).step_by(batch) {
        let action = policy
            .act(f.obs(first, batch, &mut scratch))
            .unwrap()
            .to_vec();
        assert_eq!(action.len(), batch * f.action_dim, "{}", f.name);
        let want = &want[first * f.action_dim..(first + batch) * f.action_dim];
        for (a, w) in action.iter().zip(want) {
            worst = worst.max((a - w).abs());
        }
    }
    worst
}

fn check(engine: EngineChoice) {
    let all = fixtures();
    assert_eq!(
        all.len(),
        13,
        "2 exporters × 2 batch kinds × 3 inputs, and external data"
    );
    for f in &all {
        let batches: &[usize] = if f.dynamic { &[1, 4] } else { &[1] };
        for &batch in batches {
            let mut policy = load(f, engine, batch);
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
            assert_eq!(
                (info.batch, info.action_dim),
                (batch, f.action_dim),
                "{}",
                f.name
            );
            assert_eq!(info.batch_symbol.is_some(), f.dynamic, "{}", f.name);
            let want = match batch {
                1 => &f.expected,
                _ => f
                    .expected_batch4
                    .as_ref()
                    .expect("dynamic fixtures have batch-4 outputs"),
            };
            let gap = worst_gap(f, &mut policy, batch, want);
            assert!(
                gap <= TOLERANCE,
                "{} ({engine:?}, batch {batch}): max |runtime − onnxruntime| = {gap:e}",
                f.name
            );
        }
    }
}

#[test]
fn every_fixture_runs_on_the_native_engine_and_matches_onnxruntime() {
    check(EngineChoice::Native);
}

#[test]
fn every_fixture_runs_on_tract_and_matches_onnxruntime() {
    check(EngineChoice::Tract);
}

#[test]
fn shape_subgraphs_leave_no_step_in_the_native_program() {
    // The same networks through both exporters: the TorchScript files carry the shape
    // arithmetic (Shape → Gather → Concat → Reshape, Shape → ConstantOfShape → Add → Expand),
    // the dynamo files do not. Folded, both compile to the same steps.
    let all = fixtures();
    let labels = |f: &Fixture| {
        let p = load(f, EngineChoice::Native, 1);
        p.model().program().expect("native").labels.clone()
    };
    for ts in all.iter().filter(|f| f.exporter == "torchscript") {
        let twin = all
            .iter()
            .find(|f| f.exporter == "dynamo" && f.dynamic == ts.dynamic && f.kind == ts.kind)
            .expect("a dynamo twin");
        assert_eq!(labels(ts), labels(twin), "{} vs {}", ts.name, twin.name);
    }
}

#[test]
fn a_fixed_batch_refuses_batched_calls_naming_the_fix() {
    let all = fixtures();
    let fixed = all.iter().find(|f| !f.dynamic).unwrap();
    let opts = LoadOptions {
        batch: 4,
        ..LoadOptions::default()
    };
    let e = Policy::load_with(&fixed.model, &opts)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("fixed batch of 1") && e.contains("symbolic"),
        "{e}"
    );
}
