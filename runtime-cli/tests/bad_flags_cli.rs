//! Bad or extreme values of `runtime`'s flags give a clear error before any work, never a
//! panic, an abort or a hang: each case below once broke (issue "reliability, second tour").

// The runtime's test helpers (ONNX builders, scratch directories), shared with its own tests.
#[path = "../../runtime/tests/common/mod.rs"]
mod common;

use std::path::PathBuf;
use std::process::{Command, Output};

fn state_policy() -> String {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../models/cartpole_swingup_state.onnx");
    p.to_str().unwrap().to_string()
}

fn runtime(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_runtime"))
        .args(args)
        .output()
        .expect("runtime runs")
}

/// Exit 1 or 2 with `want` in stderr, and no panic.
fn refused(out: &Output, want: &str, what: &str) {
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        matches!(out.status.code(), Some(1) | Some(2)),
        "{what}: {:?}\n{err}",
        out.status
    );
    assert!(!err.contains("panicked"), "{what}: {err}");
    assert!(err.contains(want), "{what}: expected `{want}` in:\n{err}");
}

#[test]
fn durations_and_rates_out_of_range_are_refused_with_the_range() {
    let s = state_policy();
    for v in ["nan", "-1", "1e30", "0", "inf"] {
        let out = runtime(&["bench", "--model", &s, &format!("--seconds={v}")]);
        refused(
            &out,
            "positive number of seconds",
            &format!("bench --seconds {v}"),
        );
    }
    for v in ["1e-300", "0.001", "0", "nan", "1e9"] {
        let out = runtime(&["run", "--model", &s, &format!("--hz={v}")]);
        refused(&out, "a rate from 0.1 Hz", &format!("run --hz {v}"));
    }
}

#[test]
fn counts_that_overflow_or_do_nothing_are_refused() {
    let s = state_policy();
    let dir = common::onnx::scratch("bad-counts");
    let obs = dir.join("ten_floats.f32");
    std::fs::write(&obs, [0u8; 40]).unwrap();
    let obs = obs.to_str().unwrap();
    // 4611686018427387906 × 20 bytes overflowed the size check, then panicked mid-output.
    let out = runtime(&[
        "infer",
        "--model",
        &s,
        "--obs",
        obs,
        "--count",
        "4611686018427387906",
    ]);
    refused(
        &out,
        "more bytes than this machine can address",
        "infer --count 2^62+2",
    );
    assert!(out.stdout.is_empty(), "no action before the error");
    let out = runtime(&[
        "infer",
        "--model",
        &s,
        "--obs",
        obs,
        "--count",
        "18446744073709551615",
    ]);
    refused(
        &out,
        "more bytes than this machine can address",
        "infer --count u64::MAX",
    );
    let out = runtime(&["infer", "--model", &s, "--obs", obs, "--count", "3"]);
    refused(
        &out,
        "holds 40 bytes but 3 observations",
        "infer --count 3 of 2",
    );
    let out = runtime(&["infer", "--model", &s, "--obs", obs, "--count", "0"]);
    refused(&out, "--count 0", "infer --count 0");

    let out = runtime(&["run", "--model", &s, "--episodes", "0", "--fast"]);
    refused(&out, "--episodes 0", "run --episodes 0");
    let out = runtime(&[
        "run",
        "--model",
        &s,
        "--episodes",
        "18446744073709551615",
        "--fast",
    ]);
    refused(&out, "run fewer episodes", "run --episodes u64::MAX");
    let out = runtime(&["profile", "--model", &s, "--runs", "0"]);
    refused(&out, "--runs 0", "profile --runs 0");
    let out = runtime(&["profile", "--model", &s, "--runs", "18446744073709551615"]);
    refused(&out, "1 to 100000", "profile --runs u64::MAX");
    let out = runtime(&["bench", "--model", &s, "--runs", "18446744073709551615"]);
    refused(&out, "at most 1000000", "bench --runs u64::MAX");
    let out = runtime(&["bench", "--model", &s, "--warmup", "18446744073709551615"]);
    refused(&out, "--warmup", "bench --warmup u64::MAX");
    let out = runtime(&["bench", "--model", &s, "--threads", "18446744073709551615"]);
    refused(&out, "use 1 to 1024", "bench --threads u64::MAX");
}

#[test]
fn an_endless_observation_stream_is_read_only_as_far_as_needed() {
    // `--obs /dev/zero` used to read the whole stream into memory (15 GB in 15 s).
    let s = state_policy();
    let out = runtime(&["infer", "--model", &s, "--obs", "/dev/zero", "--count", "2"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(String::from_utf8_lossy(&out.stdout).lines().count(), 2);
}

#[test]
fn output_paths_that_cannot_be_files_are_refused_before_the_run() {
    let s = state_policy();
    let dir = common::onnx::scratch("bad-outputs");
    let d = dir.to_str().unwrap().to_string();
    let started = std::time::Instant::now();
    let out = runtime(&["run", "--model", &s, "--gif", &d]);
    refused(&out, "is a directory", "run --gif DIR");
    let missing = format!("{d}/no/such/folder/ticks.csv");
    let out = runtime(&["run", "--model", &s, "--trace", &missing]);
    refused(&out, "does not exist", "run --trace in a missing folder");
    // Both before the episode (10 s of real time at the task's rate).
    assert!(
        started.elapsed().as_secs() < 8,
        "refused only after the run"
    );
}

#[test]
fn a_channels_last_pixel_policy_is_named_as_such_by_run() {
    // jax2onnx writes Flax's NHWC images as they are: `runtime run` renders channels first.
    let model = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../runtime/tests/fixtures/jax/jax2onnx_dynamic_pixels_u8.onnx");
    let out = runtime(&[
        "run",
        "--model",
        model.to_str().unwrap(),
        "--task",
        "walker_walk",
    ]);
    refused(&out, "channels last", "run of an NHWC policy");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("3 stacked 84×84 RGB frames"),
        "the note reads the layout: {err}"
    );
}
