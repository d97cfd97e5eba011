//! The policy shipped in `models/` (the README's main command runs it): trained and exported by
//! our own trainer, it must load in the runtime with its metadata and swing the cartpole up,
//! far above a random policy, in the simulator.

use std::path::Path;

use dmc::StateEnv;
use runtime::{ObsKind, Policy};

const MODEL: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../models/cartpole_swingup_state.onnx"
);

/// Return of one episode from `seed`, acting with `act`.
fn episode(env: &mut StateEnv, seed: u32, mut act: impl FnMut(&[f32]) -> Vec<f32>) -> f64 {
    let mut obs = env.reset(Some(seed)).expect("reset").observation.to_vec();
    let mut ret = 0.0;
    loop {
        let action = act(&obs);
        let step = env.step(&action).expect("the simulator steps");
        ret += step.reward;
        obs.copy_from_slice(step.observation);
        if step.last {
            return ret;
        }
    }
}

#[test]
fn shipped_cartpole_policy_swings_up_far_above_random() {
    let mut policy = Policy::load(Path::new(MODEL)).expect("models/ ships a policy that loads");
    let info = policy.info().clone();
    assert_eq!(info.task.as_deref(), Some("cartpole_swingup"));
    assert_eq!(info.obs_kind, ObsKind::State);
    let meta = info
        .metadata
        .expect("exported by our trainer, with metadata");
    assert!(meta.frames_trained > 0);

    let def = dmc::suite::get("cartpole_swingup").expect("a suite task");
    let mut env = StateEnv::new(
        def,
        &dmc::env::default_xml_dir(),
        meta.action_repeat as usize,
    )
    .expect("the simulator loads our xml/");
    let seeds = [0, 1, 2];
    let learned: Vec<f64> = seeds
        .iter()
        .map(|&s| episode(&mut env, s, |obs| policy.act(obs).expect("acts").to_vec()))
        .collect();

    // Uniform random actions in [-1, 1] (xorshift64*), the baseline a learned policy must beat.
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let mut uniform = move || {
        state ^= state >> 12;
        state ^= state << 25;
        state ^= state >> 27;
        let bits = state.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 40;
        (bits as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    };
    let random: Vec<f64> = seeds
        .iter()
        .map(|&s| episode(&mut env, s, |_| vec![uniform()]))
        .collect();

    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let (learned_mean, random_mean) = (mean(&learned), mean(&random));
    println!(
        "learned {learned:?} (mean {learned_mean:.1}), random {random:?} (mean {random_mean:.1})"
    );
    // dm_control's cartpole_swingup: a random policy scores ~30, a solved one ≥ 800.
    assert!(random_mean < 200.0, "random baseline {random_mean}");
    assert!(learned_mean >= 700.0, "shipped policy returns {learned:?}");
}
