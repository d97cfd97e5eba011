//! `LoadOptions::dense_weights = Bf16`: the actions stay within `BF16_TOLERANCE` of the exact
//! f32 ones on every reference model's observations and on the shipped pixel policy's own
//! rendered, stacked frames; the shipped state policy keeps its return; and the mode is
//! refused where the native engine does not run.

mod common;

use runtime::{EngineChoice, LoadOptions, Policy, WeightPrecision, BF16_TOLERANCE};
use std::path::{Path, PathBuf};

fn load(path: &Path, dense_weights: WeightPrecision) -> Policy {
    let opts = LoadOptions {
        engine: EngineChoice::Native,
        dense_weights,
        ..LoadOptions::default()
    };
    Policy::load_with(path, &opts).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn shipped(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../models")
        .join(name)
}

/// The largest and the mean |Δ| between two action vectors, accumulated.
#[derive(Default)]
struct Gap {
    max: f32,
    sum: f64,
    count: usize,
}

impl Gap {
    fn add(&mut self, exact: &[f32], approx: &[f32]) {
        assert_eq!(exact.len(), approx.len());
        for (e, a) in exact.iter().zip(approx) {
            let d = (e - a).abs();
            assert!(d.is_finite(), "non-finite action: f32 {e}, bf16 {a}");
            self.max = self.max.max(d);
            self.sum += d as f64;
            self.count += 1;
        }
    }

    fn check(&self, what: &str) {
        println!(
            "{what}: max |Δa| {:.2e}, mean {:.2e} over {} actions",
            self.max,
            self.sum / self.count.max(1) as f64,
            self.count
        );
        assert!(self.count > 0, "{what}: nothing compared");
        assert!(
            self.max <= BF16_TOLERANCE,
            "{what}: bf16 dense weights move an action by {}",
            self.max
        );
    }
}

#[test]
fn reference_models_act_within_the_tolerance() {
    for r in common::references() {
        let mut exact = load(&r.model, WeightPrecision::F32);
        let mut approx = load(&r.model, WeightPrecision::Bf16);
        assert_eq!(approx.info().dense_weights, WeightPrecision::Bf16);
        let labels = &approx.model().program().expect("native").labels;
        assert!(
            labels.iter().any(|l| l.ends_with("(bf16 weights)")),
            "{labels:?}"
        );
        // Two threads per observation give the bits of one, as with f32 weights.
        let mut team = load(&r.model, WeightPrecision::Bf16);
        let two = std::thread::available_parallelism().map_or(1, |n| n.get()) >= 2;
        if two {
            team.set_intra_threads(2).unwrap();
        }
        let mut gap = Gap::default();
        for i in 0..r.obs_count {
            let want = exact.act(r.obs(i)).unwrap().to_vec();
            let got = approx.act(r.obs(i)).unwrap().to_vec();
            gap.add(&want, &got);
            assert_eq!(
                team.act(r.obs(i)).unwrap(),
                got,
                "observation {i} on a team"
            );
        }
        gap.check(&r.model.display().to_string());
    }
}

#[test]
fn the_shipped_pixel_policy_acts_within_the_tolerance_on_its_own_frames() {
    use dmc::{PixelEnv, PixelOptions};
    let path = shipped("cartpole_balance_pixels.onnx");
    let mut exact = load(&path, WeightPrecision::F32);
    let mut approx = load(&path, WeightPrecision::Bf16);
    let def = dmc::suite::get("cartpole_balance").expect("a suite task");
    let mut env = PixelEnv::new(def, &dmc::env::default_xml_dir(), PixelOptions::default())
        .expect("the pixel env renders");
    let mut gap = Gap::default();
    for seed in [0u32, 1] {
        env.reset(Some(seed)).unwrap();
        // The f32 actions drive the episode; bf16 acts on the same frames beside it.
        loop {
            let action = exact.act(env.observation()).unwrap().to_vec();
            gap.add(&action, approx.act(env.observation()).unwrap());
            if env.step(&action).unwrap().last {
                break;
            }
        }
    }
    gap.check("shipped pixel policy, 2 episodes");
}

/// The shipped state policy is dense layers only (no encoder), and its swing-up actions sit
/// on the steep part of the tanh: there bf16 weights move an action by up to ≈ 1.7e-2, past
/// the 1e-2 the pixel policies keep. What matters, the return, stays the same: an episode
/// driven by the bf16 actions returns within 0.5 % of the f32 one.
#[test]
fn the_shipped_state_policy_keeps_its_return_with_bf16_weights() {
    use dmc::StateEnv;
    let path = shipped("cartpole_swingup_state.onnx");
    let mut exact = load(&path, WeightPrecision::F32);
    let mut approx = load(&path, WeightPrecision::Bf16);
    let def = dmc::suite::get("cartpole_swingup").expect("a suite task");
    let mut env = StateEnv::new(def, &dmc::env::default_xml_dir(), 2).unwrap();
    let mut episode = |driver: &mut Policy, other: &mut Policy, gap: &mut Gap| {
        let mut obs = env.reset(Some(0)).unwrap().observation.to_vec();
        let mut ret = 0.0;
        loop {
            let action = driver.act(obs.as_slice()).unwrap().to_vec();
            gap.add(&action, other.act(obs.as_slice()).unwrap());
            let step = env.step(&action).unwrap();
            ret += step.reward;
            if step.last {
                return ret;
            }
            obs = step.observation.to_vec();
        }
    };
    let mut gap = Gap::default();
    let exact_return = episode(&mut exact, &mut approx, &mut gap);
    let approx_return = episode(&mut approx, &mut exact, &mut gap);
    println!(
        "shipped state policy, 2 episodes: max |Δa| {:.2e}; return f32 {exact_return:.2}, bf16 {approx_return:.2}",
        gap.max
    );
    assert!(gap.max <= 2.5 * BF16_TOLERANCE, "max |Δa| {}", gap.max);
    assert!(
        (approx_return - exact_return).abs() <= 0.005 * exact_return,
        "return f32 {exact_return}, bf16 {approx_return}"
    );
}

#[test]
fn bf16_weights_are_refused_where_the_native_engine_does_not_run() {
    let path = shipped("cartpole_balance_pixels.onnx");
    let opts = LoadOptions {
        engine: EngineChoice::Tract,
        dense_weights: WeightPrecision::Bf16,
        ..LoadOptions::default()
    };
    let err = Policy::load_with(&path, &opts).unwrap_err().to_string();
    assert!(
        err.contains("bf16") && err.contains("f32 weights"),
        "the error names the mode and the fix: {err}"
    );
    // f32 on tract reports f32.
    let opts = LoadOptions {
        engine: EngineChoice::Tract,
        ..LoadOptions::default()
    };
    let policy = Policy::load_with(&path, &opts).unwrap();
    assert_eq!(policy.info().dense_weights, WeightPrecision::F32);
}
