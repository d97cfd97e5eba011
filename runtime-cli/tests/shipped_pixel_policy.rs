//! The pixel policy shipped in `models/` (what `./scripts/main` runs): trained from pixels and
//! exported by our own trainer. Driven by `runtime run` itself — each tick renders the camera
//! frame, stacks it with the two before and hands the u8 stack to the graph, which converts
//! it (`/255 − 0.5`) — it must balance the cartpole on seeds 0–2, far above random actions.

// The runtime's test helpers (ONNX builders, scratch directories), shared with its own tests.
#[path = "../../runtime/tests/common/mod.rs"]
mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use dmc::StateEnv;
use runtime::{ElemType, ObsKind, Policy};

fn model() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/cartpole_balance_pixels.onnx")
}

/// `runtime run --json` of one episode from `seed`, in the fixed-rate loop without waiting.
fn run_episode(seed: u32) -> serde_json::Value {
    let out = Command::new(env!("CARGO_BIN_EXE_runtime"))
        .args(["run", "--model"])
        .arg(model())
        .args(["--fast", "--json", "--seed", &seed.to_string()])
        .output()
        .expect("runtime runs");
    assert!(
        out.status.success(),
        "runtime run failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("one JSON report")
}

/// Return of an episode of uniform random actions in [-1, 1] from `seed` (xorshift64*): the
/// baseline. The return does not depend on what the policy observes, so the state env serves.
fn random_return(env: &mut StateEnv, seed: u32, state: &mut u64) -> f64 {
    env.reset(Some(seed)).expect("reset");
    let mut ret = 0.0;
    loop {
        *state ^= *state >> 12;
        *state ^= *state << 25;
        *state ^= *state >> 27;
        let bits = state.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 40;
        let action = (bits as f32 / (1u64 << 24) as f32) * 2.0 - 1.0;
        let step = env.step(&[action]).expect("the simulator steps");
        ret += step.reward;
        if step.last {
            return ret;
        }
    }
}

#[test]
fn shipped_pixel_policy_balances_from_pixels_far_above_random() {
    let policy = Policy::load(model()).expect("models/ ships a pixel policy that loads");
    let info = policy.info();
    assert_eq!(info.task.as_deref(), Some("cartpole_balance"));
    assert_eq!(info.obs_kind, ObsKind::Pixels);
    assert_eq!(info.input_type, ElemType::U8);
    assert_eq!(info.input_shape, [1, 9, 84, 84]);
    let meta = info
        .metadata
        .as_ref()
        .expect("exported by our trainer, with metadata");
    assert!(meta.frames_trained > 0);
    let last_eval = meta
        .last_eval_return
        .expect("the export records the checkpoint's evaluation");
    assert!(last_eval >= 800.0, "trainer's evaluation {last_eval}");

    let seeds = [0u32, 1, 2];
    let mut learned = Vec::new();
    for &seed in &seeds {
        let report = run_episode(seed);
        assert_eq!(report["task"], "cartpole_balance");
        // 1000 control steps at action repeat 2, every one a rendered, stacked, inferred tick.
        assert_eq!(report["ticks"], 500);
        let stages = common::stage_names(&report);
        assert_eq!(stages[..3], ["render", "stack/convert", "infer"]);
        learned.push(report["episodes"][0].as_f64().unwrap());
    }

    let def = dmc::suite::get("cartpole_balance").expect("a suite task");
    let mut env = StateEnv::new(
        def,
        &dmc::env::default_xml_dir(),
        meta.action_repeat as usize,
    )
    .expect("the simulator loads our xml/");
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let random: Vec<f64> = seeds
        .iter()
        .map(|&s| random_return(&mut env, s, &mut state))
        .collect();

    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    println!(
        "pixel policy {learned:?} (mean {:.1}), uniform random {random:?} (mean {:.1})",
        mean(&learned),
        mean(&random)
    );
    assert!(mean(&random) < 500.0, "random baseline {random:?}");
    for (seed, r) in seeds.iter().zip(&learned) {
        assert!(
            *r >= 800.0,
            "seed {seed}: the shipped pixel policy returns {r}"
        );
    }
}
