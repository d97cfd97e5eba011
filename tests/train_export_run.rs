//! The whole pipeline across the crates, as a user runs it: train a little (trainer, libtorch),
//! export the policy to ONNX, load that file in the runtime (no libtorch) and drive the task's
//! simulator (dmc) with it. At every step of a full episode the runtime's action must equal
//! libtorch's action for the same observation, so the two policies give the same return.

use std::path::PathBuf;

use dmc::StateEnv;
use runtime::{ObsKind, Policy};
use trainer::agent::HostObs;
use trainer::config::{Config, UserLayers};
use trainer::export::{export_policy, load_source};
use trainer::train::{train, TrainOptions};

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("d3rq-workspace-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("a scratch folder in the temp dir");
    dir
}

#[test]
fn trained_policy_exports_and_drives_the_simulator_in_the_runtime() {
    tch::set_num_threads(1);
    let scratch = scratch("pipeline");
    let runs = scratch.join("runs");
    let sets = [
        "task=cartpole_balance".to_string(),
        "obs=state".into(),
        "seed=5".into(),
        "train_frames=3000".into(),
        "seed_frames=1000".into(),
        "eval_every_frames=1500".into(),
        "eval_episodes=1".into(),
        "batch_size=32".into(),
        "hidden_dim=64".into(),
        "feature_dim=16".into(),
        "replay_capacity=10000".into(),
        "checkpoint_every_frames=1000".into(),
        "threads=1".into(),
        "save_gif=false".into(),
        format!("runs_dir={:?}", runs.to_str().expect("a UTF-8 temp path")),
    ];
    let config = Config::resolve(&UserLayers {
        sets: sets.to_vec(),
        ..UserLayers::default()
    })
    .expect("the test's settings are valid");
    let run = train(&TrainOptions {
        config,
        resume: None,
        progress: false,
        broker: None,
        stop: Default::default(),
    })
    .expect("a short state run trains");

    let source = load_source(Some(&run), None).expect("the run's checkpoint reads back");
    let file = scratch.join("models").join("cartpole_balance.onnx");
    let report = export_policy(&source.policy, &source.metadata, &file).expect("export");
    assert!(report.max_abs_diff <= 1e-4, "{report:?}");

    let mut policy = Policy::load(&file).expect("the runtime loads what the trainer wrote");
    let info = policy.info().clone();
    assert_eq!(info.obs_kind, ObsKind::State);
    assert_eq!(info.task.as_deref(), Some("cartpole_balance"));
    let meta = info.metadata.expect("our export carries the d3rq metadata");
    assert_eq!(meta.frames_trained, 3000);
    assert_eq!(meta.action_repeat, 2);

    let def = dmc::suite::get("cartpole_balance").expect("a suite task");
    let mut env = StateEnv::new(
        def,
        &dmc::env::default_xml_dir(),
        meta.action_repeat as usize,
    )
    .expect("the simulator loads our xml/");
    let mut obs = env.reset(Some(11)).expect("reset").observation.to_vec();
    let (mut ret, mut steps, mut worst) = (0.0, 0, 0.0f32);
    loop {
        let action = policy
            .act(obs.as_slice())
            .expect("the runtime acts")
            .to_vec();
        let reference = source
            .policy
            .act_mean_host(HostObs::State(&obs))
            .expect("libtorch acts");
        for (a, r) in action.iter().zip(&reference) {
            assert!((-1.0..=1.0).contains(a), "action {a} outside [-1, 1]");
            worst = worst.max((a - r).abs());
        }
        let step = env.step(&action).expect("the simulator steps");
        ret += step.reward;
        steps += 1;
        obs.copy_from_slice(step.observation);
        if step.last {
            break;
        }
    }
    // cartpole: 1000 control steps of 0.01 s, action repeat 2.
    assert_eq!(steps, 500);
    assert!(
        worst <= 1e-4,
        "runtime and libtorch differ by {worst} on real observations"
    );
    assert!(ret.is_finite() && ret > 0.0, "episode return {ret}");
    let _ = std::fs::remove_dir_all(&scratch);
}
