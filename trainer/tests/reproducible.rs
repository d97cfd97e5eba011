//! `trainer train --deterministic`: with one actor on the CPU, the same seed and config give
//! the same train.csv and eval.csv, bit for bit but for the columns that time the run (fps,
//! wall_s, update_ms): a short state run, and a pixel run through its seed phase and a few
//! updates; and a run SIGKILLed after a checkpoint and resumed from it (with its saved replay)
//! gives the same logs as the run that never stopped. Without the switch the sampler thread
//! draws batches ahead of the learner from the replay as it is at that moment, so a batch can
//! miss the latest episode or not, by timing.

mod common;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use common::{only_run, read_csv, run_ok, scratch, tiny_state_run, trainer, TINY_PIXEL_AGENT};
use trainer::checkpoint;

/// Columns that measure time, not learning.
const TIMING: [&str; 3] = ["fps", "wall_s", "update_ms"];

/// `file` of a run without its timing columns: header and rows.
fn logged(run: &Path, file: &str) -> (Vec<String>, Vec<Vec<String>>) {
    let (header, rows) = read_csv(&run.join(file));
    let keep: Vec<usize> = (0..header.len())
        .filter(|&i| !TIMING.contains(&header[i].as_str()))
        .collect();
    let pick = |row: &Vec<String>| keep.iter().map(|&i| row[i].clone()).collect::<Vec<_>>();
    (pick(&header), rows.iter().map(pick).collect())
}

/// `args` with its runs folder set to `runs`.
fn into(runs: &Path, args: &[String]) -> Vec<String> {
    let mut args = args.to_vec();
    let at = args.iter().position(|a| a == "--runs-dir").unwrap();
    args[at + 1] = runs.display().to_string();
    args
}

/// Runs `args` into the runs folder `dir/name`; returns the run's directory.
fn run(dir: &Path, name: &str, task: &str, args: &[String]) -> PathBuf {
    let runs = dir.join(name);
    run_ok(
        trainer()
            .args(into(&runs, args))
            .env("OMP_WAIT_POLICY", "passive"),
    );
    only_run(&runs, task).expect("the run's directory")
}

/// Runs `args` twice into two run folders under `dir` and returns both runs' directories.
fn twice(dir: &Path, task: &str, args: &[String]) -> [PathBuf; 2] {
    ["a", "b"].map(|name| run(dir, name, task, args))
}

/// Runs `args` into `dir/name`, SIGKILLs it once a checkpoint after its first updates is on
/// disk (before the run's end), and resumes it from that checkpoint to the end.
fn killed_and_resumed(dir: &Path, name: &str, task: &str, args: &[String]) -> PathBuf {
    let runs = dir.join(name);
    let mut child = trainer()
        .args(into(&runs, args))
        .env("OMP_WAIT_POLICY", "passive")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("trainer starts");
    let start = Instant::now();
    let run = loop {
        assert!(
            start.elapsed() < Duration::from_secs(600),
            "no checkpoint with updates within 10 minutes"
        );
        if let Some(run) = only_run(&runs, task) {
            if let Ok(c) = checkpoint::load(&run.join(checkpoint::CHECKPOINT_FILE)) {
                if c.state.counters.updates > 0 {
                    child.kill().expect("SIGKILL");
                    let _ = child.wait();
                    break run;
                }
            }
        }
        if let Ok(Some(status)) = child.try_wait() {
            panic!("the run ended ({status}) before it could be killed");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    run_ok(
        trainer()
            .args(["train", "--no-progress", "--resume", run.to_str().unwrap()])
            .env("OMP_WAIT_POLICY", "passive"),
    );
    let resumes = checkpoint::load(&run.join(checkpoint::CHECKPOINT_FILE))
        .unwrap()
        .state
        .counters
        .resumes;
    assert_eq!(resumes, 1, "the run was killed before its end and resumed");
    run
}

fn assert_same_logs(runs: &[PathBuf; 2], updates_at_least: f64) {
    for file in ["train.csv", "eval.csv"] {
        let (a, b) = (logged(&runs[0], file), logged(&runs[1], file));
        assert!(!a.1.is_empty(), "{file} has rows");
        assert_eq!(
            a,
            b,
            "{file} differs between two runs of one seed ({} and {})",
            runs[0].display(),
            runs[1].display()
        );
    }
    let (h, rows) = read_csv(&runs[0].join("train.csv"));
    let updates = common::column(&h, &rows, "updates");
    let last = updates.last().copied().unwrap_or(0.0);
    assert!(
        last >= updates_at_least,
        "{last} updates: the learner must have run"
    );
}

#[test]
fn a_state_run_repeats_bit_for_bit_and_a_killed_one_resumes_to_the_same_logs() {
    let dir = scratch("reproducible-state");
    // Checkpoints (and the replay saved with them) at every 1000 frames.
    let mut args = tiny_state_run(&dir.join("unused"), 4000);
    args.extend(["--deterministic".into(), "--save-replay".into()]);
    let [a, b] = twice(&dir, "cartpole_balance", &args);
    assert_same_logs(&[a.clone(), b], 500.0);
    let c = killed_and_resumed(&dir, "c", "cartpole_balance", &args);
    assert_same_logs(&[a, c], 500.0);
}

/// The second run is killed after its checkpoint at 2000 frames (the first with updates) and
/// resumed: its logs equal those of the run that never stopped, and so show both that a pixel
/// run repeats and that it resumes exactly.
#[test]
fn a_pixel_run_killed_after_its_first_updates_resumes_to_the_same_logs() {
    let dir = scratch("reproducible-pixels");
    let mut args: Vec<String> = [
        "train",
        "--task",
        "cartpole_balance",
        "--no-progress",
        "--threads",
        "1",
        "--frames",
        "3000",
        "--deterministic",
        "--save-replay",
        "--runs-dir",
        "unused",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    args.extend(TINY_PIXEL_AGENT.iter().map(|s| s.to_string()));
    for set in [
        "seed_frames=1000",
        "eval_every_frames=1000",
        "eval_episodes=1",
        "save_gif=false",
        "checkpoint_every_frames=1000",
    ] {
        args.extend(["--set".into(), set.into()]);
    }
    let a = run(&dir, "a", "cartpole_balance", &args);
    let b = killed_and_resumed(&dir, "b", "cartpole_balance", &args);
    assert_same_logs(&[a, b], 200.0);
}
