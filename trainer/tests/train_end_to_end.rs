//! End-to-end training runs of the `trainer` binary: a short pixel run
//! that exercises every part, a state run that must beat a random policy on cartpole_balance,
//! a two-actor run that keeps DrQ-v2's update ratio, and two pixel actors in child processes.

mod common;

use common::*;
use trainer::checkpoint;
use trainer::config::{Config, UserLayers};
use trainer::env::make_env;
use trainer::rng::Rng;

fn args(runs: &std::path::Path, extra: &[&str]) -> Vec<String> {
    let mut v: Vec<String> = [
        "train",
        "--no-progress",
        "--runs-dir",
        runs.to_str().unwrap(),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    v.extend(extra.iter().map(|s| s.to_string()));
    v
}

#[test]
fn short_pixel_run_writes_every_artifact() {
    let runs = scratch("pixels");
    let mut extra = vec![
        "--task",
        "cartpole_swingup",
        "--obs",
        "pixels",
        "--frames",
        "2400",
        "--seed",
        "3",
        "--set",
        "seed_frames=800",
        "--set",
        "eval_every_frames=1200",
        "--set",
        "eval_episodes=1",
        "--set",
        "checkpoint_every_frames=1000",
        "--set",
        "precision=bf16",
        "--set",
        "channels_last=true",
    ];
    extra.extend_from_slice(TINY_PIXEL_AGENT);
    let out = run_ok(trainer().args(args(&runs, &extra)));
    let dir = run_dir_of(&out);
    assert!(
        dir.starts_with(runs.join("cartpole_swingup")),
        "{}",
        dir.display()
    );
    assert!(dir.file_name().unwrap().to_string_lossy().ends_with("_s3"));
    for f in [
        "config.toml",
        "run.toml",
        "train.csv",
        "eval.csv",
        "curve.png",
        "eval.gif",
        "checkpoint.d3rq",
    ] {
        assert!(dir.join(f).is_file(), "{f} missing");
    }
    assert_eq!(
        &std::fs::read(dir.join("eval.gif")).unwrap()[..6],
        b"GIF89a"
    );
    assert_eq!(&std::fs::read(dir.join("curve.png")).unwrap()[1..4], b"PNG");
    let config = Config::from_file(&dir.join("config.toml")).unwrap();
    assert_eq!(
        (config.batch_size, config.train_frames, config.seed),
        (8, 2400, 3)
    );
    let run = std::fs::read_to_string(dir.join("run.toml")).unwrap();
    for key in ["mujoco = \"2.2", "libtorch = \"2.11", "trainer = "] {
        assert!(run.contains(key), "run.toml lacks {key}: {run}");
    }
    let (h, rows) = read_csv(&dir.join("train.csv"));
    assert_eq!(rows.len(), 2, "two 500-step episodes in 1200 steps");
    let loss = column(&h, &rows, "critic_loss");
    assert!(loss[0].is_nan() || loss[0].is_finite());
    assert!(
        loss[1].is_finite(),
        "the second episode saw updates: {rows:?}"
    );
    // The learner's update time: empty before the first update, positive after.
    let update_ms = column(&h, &rows, "update_ms");
    assert!(
        update_ms[0].is_nan(),
        "no update in the first episode: {rows:?}"
    );
    assert!(
        update_ms[1] > 0.0,
        "the second episode's update time: {rows:?}"
    );
    let (h, rows) = read_csv(&dir.join("eval.csv"));
    assert_eq!(column(&h, &rows, "frame"), vec![0.0, 1200.0, 2400.0]);
    let c = checkpoint::load(&dir.join("checkpoint.d3rq")).unwrap();
    assert_eq!(c.state.counters.global_step, 1200);
    // Updates on every 2nd step from step 400, once the first episode is in the replay
    // (step 500): steps 500, 502, ..., 1198.
    assert_eq!(c.state.counters.updates, 350);
    assert!(c.tensor("encoder.convnet.0.weight").is_some());
    std::fs::remove_dir_all(&runs).unwrap();
}

/// Mean return of uniform random actions over `episodes` episodes from `seed`.
fn random_policy_return(task: &str, episodes: usize, seed: u32) -> f64 {
    let config = Config::resolve(&UserLayers {
        sets: vec![format!("task={task}"), "obs=state".into()],
        ..Default::default()
    })
    .unwrap();
    let mut env = make_env(&config, false).unwrap();
    let mut rng = Rng::new(7);
    let mut total = 0.0;
    for ep in 0..episodes {
        env.reset(if ep == 0 { Some(seed) } else { None }).unwrap();
        loop {
            let a: Vec<f32> = (0..env.action_dim())
                .map(|_| rng.uniform_range(-1.0, 1.0) as f32)
                .collect();
            let s = env.step(&a).unwrap();
            total += s.reward as f64;
            if s.last {
                break;
            }
        }
    }
    total / episodes as f64
}

#[test]
fn state_run_beats_a_random_policy_on_cartpole_balance() {
    let random = random_policy_return("cartpole_balance", 3, 1);
    let runs = scratch("state");
    let out = run_ok(trainer().args(args(
        &runs,
        &[
            "--task",
            "cartpole_balance",
            "--obs",
            "state",
            "--frames",
            "12000",
            "--seed",
            "1",
            "--set",
            "seed_frames=2000",
            "--set",
            "eval_every_frames=4000",
            "--set",
            "eval_episodes=3",
            "--set",
            "batch_size=128",
            "--set",
            "hidden_dim=256",
            "--set",
            "save_gif=false",
            "--set",
            "replay_capacity=20000",
        ],
    )));
    let dir = run_dir_of(&out);
    let (h, rows) = read_csv(&dir.join("eval.csv"));
    let returns = column(&h, &rows, "episode_return");
    let last = *returns.last().unwrap();
    assert!(
        last > (1.5 * random).max(random + 150.0),
        "trained return {last:.1} vs random {random:.1} (evals {returns:?})"
    );
    std::fs::remove_dir_all(&runs).unwrap();
}

#[test]
fn two_actors_keep_the_update_ratio() {
    let runs = scratch("actors");
    let out = run_ok(trainer().args(args(
        &runs,
        &[
            "--task",
            "cartpole_balance",
            "--obs",
            "state",
            "--frames",
            "6000",
            "--actors",
            "2",
            "--set",
            "seed_frames=1000",
            "--set",
            "eval_every_frames=3000",
            "--set",
            "eval_episodes=1",
            "--set",
            "batch_size=32",
            "--set",
            "hidden_dim=64",
            "--set",
            "save_gif=false",
            "--set",
            "replay_capacity=20000",
            "--set",
            "actor_sync_every=5",
        ],
    )));
    let dir = run_dir_of(&out);
    let c = checkpoint::load(&dir.join("checkpoint.d3rq"))
        .unwrap()
        .state;
    assert_eq!(c.counters.global_step, 3000);
    assert_eq!(c.actor_rngs.len(), 2);
    // One update per 2 agent steps from when the replay first held the seed steps (≥ step
    // 500, once an episode was committed), give or take the actors' slack of 2 · 2 steps.
    let max_updates = (3000 - 500) / 2 + 1;
    assert!(
        c.counters.updates <= max_updates && c.counters.updates + 2 * 250 + 4 >= max_updates,
        "updates {} for 3000 steps",
        c.counters.updates
    );
    let (h, rows) = read_csv(&dir.join("train.csv"));
    assert!(rows.len() >= 4, "episodes from both actors: {}", rows.len());
    let frames = column(&h, &rows, "frame");
    assert!(frames.windows(2).all(|w| w[0] <= w[1]));
    // Evaluations ran beside training: one from the start, one past each multiple of 3000
    // frames (where the learner handed its weights over), the final weights last; each row
    // is logged for the frame whose weights it evaluated.
    let (h, rows) = read_csv(&dir.join("eval.csv"));
    let eval_frames = column(&h, &rows, "frame");
    assert_eq!(eval_frames.first(), Some(&0.0), "{eval_frames:?}");
    assert_eq!(eval_frames.last(), Some(&6000.0), "{eval_frames:?}");
    assert!(
        eval_frames.windows(2).all(|w| w[0] < w[1]),
        "{eval_frames:?}"
    );
    assert!(
        eval_frames.iter().any(|&f| (3000.0..6000.0).contains(&f)),
        "an evaluation between: {eval_frames:?}"
    );
    assert!(column(&h, &rows, "episode_return")
        .iter()
        .all(|r| r.is_finite()));
    assert_eq!(c.last_eval_frame, Some(6000));
    std::fs::remove_dir_all(&runs).unwrap();
}

#[test]
fn two_pixel_actors_in_processes_train() {
    let runs = scratch("actor-processes");
    let mut extra = vec![
        "--task",
        "cartpole_swingup",
        "--obs",
        "pixels",
        "--frames",
        "2400",
        "--actors",
        "2",
        "--set",
        "actor_processes=true",
        "--set",
        "seed_frames=800",
        "--set",
        "eval_every_frames=2400",
        "--set",
        "eval_episodes=1",
        "--set",
        "save_gif=false",
    ];
    extra.extend_from_slice(TINY_PIXEL_AGENT);
    let out = run_ok(trainer().args(args(&runs, &extra)));
    let dir = run_dir_of(&out);
    let c = checkpoint::load(&dir.join("checkpoint.d3rq"))
        .unwrap()
        .state;
    assert_eq!(c.counters.global_step, 1200);
    assert!(
        c.counters.updates > 0,
        "the learner trained on their frames"
    );
    let (h, rows) = read_csv(&dir.join("train.csv"));
    assert!(rows.len() >= 2, "episodes from both actors: {}", rows.len());
    let returns = column(&h, &rows, "episode_return");
    assert!(returns.iter().all(|r| r.is_finite() && *r >= 0.0));
    std::fs::remove_dir_all(&runs).unwrap();
}
