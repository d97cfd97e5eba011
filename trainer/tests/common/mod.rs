//! Helpers shared by the end-to-end tests: running the `trainer` binary and reading runs.

#![allow(dead_code)]

pub mod redis_server;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The trainer binary cargo built for these tests.
pub fn trainer() -> Command {
    Command::new(env!("CARGO_BIN_EXE_trainer"))
}

/// The research binary (`trainer-lab`) cargo built for these tests.
#[allow(dead_code)] // used by the tests of the research commands only
pub fn lab() -> Command {
    Command::new(env!("CARGO_BIN_EXE_trainer-lab"))
}

/// A pixel agent small enough for CI: tiny batch and networks, a small replay.
#[allow(dead_code)] // not every test binary trains pixels
pub const TINY_PIXEL_AGENT: &[&str] = &[
    "--set",
    "batch_size=8",
    "--set",
    "hidden_dim=32",
    "--set",
    "feature_dim=16",
    "--set",
    "replay_capacity=5000",
];

/// The remote actor binary (the `actor` crate, no libtorch), built beside the trainer's:
/// `cargo test --workspace` builds it (the actor crate has integration tests); alone,
/// `cargo build -p actor` (with this profile's flags) first.
pub fn actor() -> Command {
    let trainer = Path::new(env!("CARGO_BIN_EXE_trainer"));
    let path = trainer.with_file_name("actor");
    assert!(
        path.exists(),
        "{} is not built: run the tests with `cargo test --workspace`, or `cargo build -p actor` \
         (--release for a release test run) first",
        path.display()
    );
    Command::new(path)
}

pub use fuzzkit::scratch::Scratch;

/// A fresh scratch directory for one test (`fuzzkit::scratch`): removed when it passes, kept
/// when it fails.
pub fn scratch(name: &str) -> Scratch {
    fuzzkit::scratch::scratch("e2e", name)
}

/// Runs `cmd`, failing the test with its output if it fails.
pub fn run_ok(cmd: &mut Command) -> Output {
    let out = cmd.output().expect("the trainer binary runs");
    assert!(
        out.status.success(),
        "trainer failed ({}):\nstdout:\n{}\nstderr:\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// The run directory a finished `trainer train` printed last.
pub fn run_dir_of(out: &Output) -> PathBuf {
    let text = String::from_utf8_lossy(&out.stdout);
    PathBuf::from(
        text.lines()
            .last()
            .expect("the run directory is printed")
            .trim(),
    )
}

/// The only run directory under `runs/<task>/`.
pub fn only_run(runs: &Path, task: &str) -> Option<PathBuf> {
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(runs.join(task))
        .ok()?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .collect();
    dirs.sort();
    dirs.pop()
}

/// Parsed rows of a CSV log: the header and each row's cells.
pub fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    let header = lines
        .next()
        .unwrap_or_default()
        .split(',')
        .map(str::to_string)
        .collect();
    let rows = lines
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect();
    (header, rows)
}

/// Column `name` of `rows` parsed as f64 (empty cells are NaN).
pub fn column(header: &[String], rows: &[Vec<String>], name: &str) -> Vec<f64> {
    let i = header
        .iter()
        .position(|h| h == name)
        .unwrap_or_else(|| panic!("no column {name}"));
    rows.iter()
        .map(|r| r[i].parse().unwrap_or(f64::NAN))
        .collect()
}

/// `train` of a state cartpole_balance run of `frames` frames with small networks (1000
/// frames: under 2 s), written to `runs`: the run the CLI tests start from.
pub fn tiny_state_run(runs: &Path, frames: u64) -> Vec<String> {
    let mut args: Vec<String> = [
        "train",
        "--task",
        "cartpole_balance",
        "--obs",
        "state",
        "--no-progress",
        "--threads",
        "1",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    args.extend(["--frames".into(), frames.to_string()]);
    args.extend(["--runs-dir".into(), runs.display().to_string()]);
    for set in [
        "seed_frames=500",
        "eval_every_frames=1000",
        "eval_episodes=1",
        "batch_size=32",
        "hidden_dim=64",
        "save_gif=false",
        "checkpoint_every_frames=1000",
    ] {
        args.extend(["--set".into(), set.into()]);
    }
    args
}
