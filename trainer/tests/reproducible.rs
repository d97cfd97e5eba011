//! `trainer train --deterministic`: with one actor on the CPU, the same seed and config give
//! the same train.csv and eval.csv, bit for bit but for the columns that time the run (fps,
//! wall_s, update_ms): a short state run, and a pixel run through its seed phase and a few
//! updates. Without the switch the sampler thread draws batches ahead of the learner from the
//! replay as it is at that moment, so a batch can miss the latest episode or not, by timing.

mod common;

use std::path::Path;

use common::{only_run, read_csv, run_ok, scratch, tiny_state_run, trainer, TINY_PIXEL_AGENT};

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

/// Runs `args` twice into two run folders under `dir` and returns both runs' directories.
fn twice(dir: &Path, task: &str, args: &[String]) -> [std::path::PathBuf; 2] {
    ["a", "b"].map(|name| {
        let runs = dir.join(name);
        let mut args = args.to_vec();
        let at = args.iter().position(|a| a == "--runs-dir").unwrap();
        args[at + 1] = runs.display().to_string();
        run_ok(trainer().args(&args).env("OMP_WAIT_POLICY", "passive"));
        only_run(&runs, task).expect("the run's directory")
    })
}

fn assert_same_logs(runs: &[std::path::PathBuf; 2], updates_at_least: f64) {
    for file in ["train.csv", "eval.csv"] {
        let (a, b) = (logged(&runs[0], file), logged(&runs[1], file));
        assert!(!a.1.is_empty(), "{file} has rows");
        assert_eq!(a, b, "{file} differs between two runs of one seed");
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
fn a_state_run_repeats_bit_for_bit() {
    let dir = scratch("reproducible-state");
    let mut args = tiny_state_run(&dir.join("unused"), 3000);
    args.push("--deterministic".into());
    let runs = twice(&dir, "cartpole_balance", &args);
    assert_same_logs(&runs, 500.0);
}

#[test]
fn a_pixel_run_repeats_bit_for_bit_through_its_first_updates() {
    let dir = scratch("reproducible-pixels");
    let mut args: Vec<String> = [
        "train",
        "--task",
        "cartpole_balance",
        "--no-progress",
        "--threads",
        "1",
        "--frames",
        "2000",
        "--deterministic",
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
    ] {
        args.extend(["--set".into(), set.into()]);
    }
    let runs = twice(&dir, "cartpole_balance", &args);
    assert_same_logs(&runs, 200.0);
}
