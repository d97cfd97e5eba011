//! The acting core (`acting::Actor`, the policy on the runtime's native engine) takes the
//! action libtorch's policy would: at every step of an episode, on the actor's own observation
//! and the same noise, the recorded action equals DrQ-v2's exploration around libtorch's mean
//! within 1e-5 — through the seed phase (uniform) and after it (mean + σ ε, clamped).

mod common;

use acting::explore::explore;
use acting::{Actor, Exploration};
use runtime::contract::PolicyMetadata;
use runtime::EngineKind;
use tch::Device;
use trainer::agent::{AgentSpec, Policy};
use trainer::config::{Config, UserLayers};
use trainer::env::make_env;
use trainer::export::{export_policy, policy_metadata};
use trainer::rng::Rng;

const TOLERANCE: f32 = 1e-5;
const SEED_STEPS: u64 = 10;
const STEPS: u64 = 60;

fn config(task: &str, obs: &str) -> Config {
    Config::resolve(&UserLayers {
        sets: vec![format!("task={task}"), format!("obs={obs}")],
        ..Default::default()
    })
    .unwrap()
}

fn metadata(config: &Config, policy: &Policy) -> PolicyMetadata {
    let task = dmc::Env::new(
        dmc::suite::get(&config.task).unwrap(),
        &trainer::env::xml_dir(),
    )
    .unwrap();
    policy_metadata(config, policy.spec().obs, task.action_spec(), 0, None)
}

fn acts_as_libtorch(task: &str, obs: &str) {
    let config = config(task, obs);
    let env = make_env(&config, false).unwrap();
    let spec = AgentSpec::from_config(&config, env.obs_shape(), env.action_dim()).exported();
    tch::manual_seed(5);
    let policy = Policy::new(spec, Device::Cpu);
    policy.spread_weights();
    let dir = common::scratch(&format!("acting-parity-{obs}"));
    let path = dir.join("policy.onnx");
    export_policy(&policy, &metadata(&config, &policy), &path).unwrap();
    let onnx = runtime::Policy::load(&path).unwrap();
    assert_eq!(
        onnx.info().engine,
        EngineKind::Native,
        "acts on the native engine"
    );

    let exploration = Exploration {
        schedule: config.schedule().unwrap(),
        seed_steps: SEED_STEPS,
    };
    let mut actor = Actor::new(env, exploration, Rng::for_stream(config.seed, 0));
    actor.set_policy(onnx, 1).unwrap();
    actor.reset(Some(3)).unwrap();
    let a = actor.env_mut().action_dim();
    let mut worst = 0.0f32;
    for step in 0..STEPS {
        let mean = policy.act_mean_host(actor.env_mut().observation()).unwrap();
        let mut noise = actor.rng().clone();
        let expected = explore(
            Some(&mean),
            a,
            step,
            SEED_STEPS,
            exploration.schedule.value(step),
            &mut noise,
        );
        let last = actor.step(step).unwrap().last;
        let taken = &actor.episode().actions()[step as usize * a..(step as usize + 1) * a];
        for (x, y) in taken.iter().zip(&expected) {
            worst = worst.max((x - y).abs());
        }
        assert_eq!(actor.rng(), &noise, "the same draws at step {step}");
        assert!(!last, "{task} episodes are longer than {STEPS} steps");
    }
    eprintln!("{task} {obs}: max |runtime − libtorch| over {STEPS} actions: {worst:e}");
    assert!(worst <= TOLERANCE, "{task} {obs}: {worst:e}");
}

#[test]
fn the_acting_core_takes_libtorchs_actions_on_state() {
    acts_as_libtorch("cartpole_swingup", "state");
}

#[test]
fn the_acting_core_takes_libtorchs_actions_on_pixels() {
    acts_as_libtorch("cartpole_swingup", "pixels");
}
