//! An actor env in a child process (`actor_processes = true`) gives the agent exactly what the
//! in-process pixel env gives: the same stacked observations, replay frames, pictures, rewards
//! and episode ends, byte for byte, from the same seed and actions.

use std::process::Command;

use trainer::agent::HostObs;
use trainer::config::{Config, UserLayers};
use trainer::env::{make_env, AgentEnv, ProcessPixelAgentEnv, ENV_WORKER_SUBCOMMAND};
use trainer::replay::ObsRef;
use trainer::rng::Rng;

fn pixels(env: &dyn AgentEnv) -> Vec<u8> {
    match env.observation() {
        HostObs::Pixels(p) => p.to_vec(),
        HostObs::State(_) => panic!("a pixel env gave states"),
    }
}

fn frame(env: &dyn AgentEnv) -> Vec<u8> {
    match env.replay_obs() {
        ObsRef::Frame(f) => f.to_vec(),
        ObsRef::State(_) => panic!("a pixel env gave a state to the replay"),
    }
}

fn picture(env: &mut dyn AgentEnv) -> Vec<u8> {
    env.picture()
        .unwrap()
        .expect("pixel envs have pictures")
        .rgb
        .to_vec()
}

#[test]
fn a_process_env_equals_the_in_process_env() {
    let config = Config::resolve(&UserLayers {
        sets: vec!["task=walker_walk".into(), "obs=pixels".into()],
        ..Default::default()
    })
    .unwrap();
    let mut local = make_env(&config, false).unwrap();
    let mut worker = Command::new(env!("CARGO_BIN_EXE_trainer"));
    worker.arg(ENV_WORKER_SUBCOMMAND);
    let mut remote = ProcessPixelAgentEnv::spawn_with(&config, worker).unwrap();
    assert_eq!(remote.obs_shape(), local.obs_shape());
    assert_eq!(remote.replay_layout(), local.replay_layout());
    assert_eq!(remote.action_dim(), local.action_dim());

    let mut rng = Rng::new(9);
    let mut action = vec![0f32; local.action_dim()];
    for episode in 0..2u32 {
        local.reset(Some(40 + episode)).unwrap();
        remote.reset(Some(40 + episode)).unwrap();
        for step in 0..40 {
            assert_eq!(pixels(&remote), pixels(&*local), "obs, step {step}");
            assert_eq!(frame(&remote), frame(&*local), "replay frame, step {step}");
            assert_eq!(
                picture(&mut remote),
                picture(&mut *local),
                "picture, step {step}"
            );
            for a in action.iter_mut() {
                *a = rng.uniform() as f32 * 2.0 - 1.0;
            }
            let (l, r) = (local.step(&action).unwrap(), remote.step(&action).unwrap());
            assert_eq!(r, l, "step {step} of episode {episode}");
        }
    }
}
