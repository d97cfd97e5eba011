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
    assert_eq!(remote.obs_shape(), local.obs_shape());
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

/// The pids of `parent`'s child processes.
fn children(parent: u32) -> Vec<u32> {
    let out = Command::new("pgrep")
        .args(["-P", &parent.to_string()])
        .output()
        .expect("pgrep runs");
    String::from_utf8_lossy(&out.stdout)
        .split_whitespace()
        .filter_map(|p| p.parse().ok())
        .collect()
}

#[test]
fn a_hung_env_process_stops_the_run_with_a_checkpoint_to_resume_from() {
    let runs = std::env::temp_dir().join(format!("d3rq-hung-worker-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&runs);
    let mut args: Vec<String> = [
        "train",
        "--task",
        "cartpole_balance",
        "--actors",
        "2",
        "--frames",
        "100000",
        "--no-progress",
        "--threads",
        "1",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    args.extend(["--runs-dir".into(), runs.display().to_string()]);
    for set in [
        "worker_timeout_seconds=3",
        "eval_episodes=1",
        "save_gif=false",
        "replay_capacity=20000",
    ] {
        args.extend(["--set".into(), set.into()]);
    }
    let mut run = Command::new(env!("CARGO_BIN_EXE_trainer"))
        .args(&args)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("trainer starts");
    // Once an episode is logged (steps were taken) and both actors' env processes are up,
    // stop one: alive, pipes open, never answering.
    let start = std::time::Instant::now();
    let victim = loop {
        let kids = children(run.id());
        let logged = std::fs::read_dir(runs.join("cartpole_balance"))
            .ok()
            .and_then(|mut d| d.next())
            .and_then(|e| std::fs::read_to_string(e.ok()?.path().join("train.csv")).ok())
            .is_some_and(|t| t.lines().count() > 1);
        if kids.len() == 2 && logged {
            break kids[1];
        }
        assert!(start.elapsed().as_secs() < 300, "no episode: {kids:?}");
        if let Some(status) = run.try_wait().unwrap() {
            let mut err = String::new();
            let _ = std::io::Read::read_to_string(run.stderr.as_mut().unwrap(), &mut err);
            panic!("the run ended early ({status}):\n{err}");
        }
        std::thread::sleep(std::time::Duration::from_millis(100));
    };
    let stopped = Command::new("kill")
        .args(["-STOP", &victim.to_string()])
        .status()
        .unwrap();
    assert!(stopped.success());
    let out = run.wait_with_output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains(&format!("pid {victim}")), "{err}");
    assert!(err.contains("no reply within 3s"), "{err}");
    assert!(
        err.contains("stopped with a checkpoint") && err.contains("--resume"),
        "{err}"
    );
    let dir = std::fs::read_dir(runs.join("cartpole_balance"))
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    let ckpt = trainer::checkpoint::load(&dir.join(trainer::checkpoint::CHECKPOINT_FILE))
        .expect("the checkpoint written when the actor failed");
    assert!(ckpt.state.counters.global_step > 0 && ckpt.state.counters.global_episode > 0);
    assert!(
        children(std::process::id()).iter().all(|&p| p != victim),
        "the hung worker was left behind"
    );
    let _ = std::fs::remove_dir_all(runs);
}
