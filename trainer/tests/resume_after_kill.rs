//! Checkpoints and resume: a run is SIGKILLed mid-way, resumed from its last
//! checkpoint, and finishes with its counters continuing and its logs consistent; damaged
//! checkpoints are refused with a clear error.

mod common;

use std::time::{Duration, Instant};

use common::*;
use trainer::checkpoint;

const FRAMES: u64 = 8000;

fn base_args(runs: &std::path::Path) -> Vec<String> {
    [
        "train",
        "--task",
        "cartpole_balance",
        "--obs",
        "state",
        "--frames",
        &FRAMES.to_string(),
        "--runs-dir",
        runs.to_str().unwrap(),
        "--no-progress",
        "--set",
        "seed_frames=1000",
        "--set",
        "checkpoint_every_frames=1000",
        "--set",
        "eval_every_frames=2000",
        "--set",
        "eval_episodes=1",
        "--set",
        "batch_size=32",
        "--set",
        "hidden_dim=64",
        "--set",
        "replay_capacity=20000",
        "--set",
        "save_gif=false",
        "--threads",
        "1",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect()
}

#[test]
fn sigkilled_run_resumes_with_counters_continuing() {
    let runs = scratch("resume");
    let mut child = trainer()
        .args(base_args(&runs))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("trainer starts");
    // Wait for a checkpoint past the seed phase (updates have happened), then SIGKILL.
    let start = Instant::now();
    let (dir, killed_at) = loop {
        assert!(
            start.elapsed() < Duration::from_secs(600),
            "no checkpoint within 10 minutes"
        );
        if let Some(dir) = only_run(&runs, "cartpole_balance") {
            if let Ok(c) = checkpoint::load(&dir.join(checkpoint::CHECKPOINT_FILE)) {
                if c.state.counters.updates > 0 {
                    child.kill().expect("SIGKILL");
                    let _ = child.wait();
                    break (dir, c.state.counters);
                }
            }
        }
        if let Ok(Some(status)) = child.try_wait() {
            panic!("the run ended ({status}) before it could be killed");
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    // The checkpoint on disk after the kill is intact (atomic writes), maybe newer than seen.
    let state = checkpoint::load(&dir.join(checkpoint::CHECKPOINT_FILE))
        .unwrap()
        .state;
    // An evaluation due at a checkpoint's frame runs first, so the checkpoint records the
    // evaluation of its own weights (every 2000 frames here, checkpoints every 1000).
    let frame = state.counters.global_step * 2;
    assert_eq!(
        state.last_eval_frame,
        Some(frame / 2000 * 2000),
        "at frame {frame}"
    );
    let at_kill = state.counters;
    assert!(at_kill.global_step >= killed_at.global_step);
    assert!(
        at_kill.global_step * 2 < FRAMES,
        "killed mid-way, at {}",
        at_kill.global_step * 2
    );

    // Damaged copies are refused with an error that says what is wrong.
    let bytes = std::fs::read(dir.join(checkpoint::CHECKPOINT_FILE)).unwrap();
    for (damage, needle) in [("truncate", "truncated"), ("flip", "corrupt")] {
        let copy = runs.join(format!("copy-{damage}"));
        std::fs::create_dir_all(&copy).unwrap();
        for f in ["config.toml", "train.csv", "eval.csv"] {
            let _ = std::fs::copy(dir.join(f), copy.join(f));
        }
        let mut b = bytes.clone();
        if damage == "truncate" {
            b.truncate(b.len() * 2 / 3);
        } else {
            let i = b.len() / 2;
            b[i] ^= 0x10;
        }
        std::fs::write(copy.join(checkpoint::CHECKPOINT_FILE), &b).unwrap();
        let out = trainer()
            .args(["train", "--no-progress", "--resume", copy.to_str().unwrap()])
            .output()
            .unwrap();
        assert!(!out.status.success());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains(needle) && err.contains("checkpoint.d3rq"),
            "{damage}: {err}"
        );
    }

    // Resume to the end.
    let out = run_ok(trainer().args(["train", "--no-progress", "--resume", dir.to_str().unwrap()]));
    assert_eq!(run_dir_of(&out), dir);
    let end = checkpoint::load(&dir.join(checkpoint::CHECKPOINT_FILE))
        .unwrap()
        .state
        .counters;
    assert_eq!(end.global_step * 2, FRAMES);
    assert_eq!(end.resumes, 1);
    assert!(
        end.updates > at_kill.updates,
        "updates continue: {} → {}",
        at_kill.updates,
        end.updates
    );
    assert!(end.global_episode > at_kill.global_episode);

    // Logs: frames strictly increasing, no row repeated after the resume, episodes counted on.
    let (h, rows) = read_csv(&dir.join("train.csv"));
    let frames = column(&h, &rows, "frame");
    let episodes = column(&h, &rows, "episode");
    assert!(
        frames.windows(2).all(|w| w[0] < w[1]),
        "train.csv frames: {frames:?}"
    );
    assert!(
        episodes.windows(2).all(|w| w[1] == w[0] + 1.0),
        "train.csv episodes: {episodes:?}"
    );
    assert_eq!(*frames.last().unwrap() as u64, FRAMES);
    let (h, rows) = read_csv(&dir.join("eval.csv"));
    let eval_frames = column(&h, &rows, "frame");
    assert!(
        eval_frames.windows(2).all(|w| w[0] < w[1]),
        "eval.csv frames: {eval_frames:?}"
    );
    assert_eq!(eval_frames, vec![0.0, 2000.0, 4000.0, 6000.0, 8000.0]);
    let run_toml = std::fs::read_to_string(dir.join("run.toml")).unwrap();
    assert!(run_toml.contains("resumes = 1"), "{run_toml}");
    std::fs::remove_dir_all(&runs).unwrap();
}

#[test]
fn resume_of_something_that_is_not_a_run_says_so() {
    let dir = scratch("not-a-run");
    let out = trainer()
        .args(["train", "--no-progress", "--resume", dir.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("config.toml"));
    std::fs::remove_dir_all(&dir).unwrap();
}
