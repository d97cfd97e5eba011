//! `runtime run` end to end: a foreign DrQ-v2 actor driving a simulated DMC task.

// The runtime's test helpers (ONNX builders, scratch directories), shared with its own tests.
#[path = "../../runtime/tests/common/mod.rs"]
mod common;

use std::path::PathBuf;
use std::process::Command;

fn reference_model(name: &str) -> PathBuf {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/onnx-reference")
        .join(name);
    assert!(
        p.is_file(),
        "reference model missing at {}: the tests need ../shared beside the repository",
        p.display()
    );
    p
}

fn run(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_runtime"))
        .arg("run")
        .args(args)
        .output()
        .expect("runtime runs")
}

#[test]
fn a_pixel_policy_runs_a_full_episode_and_reports_every_stage() {
    let model = reference_model("drqv2_actor_u8_a6.onnx");
    let gif = std::env::temp_dir().join(format!("runtime-run-{}.gif", std::process::id()));
    let out = run(&[
        "--model",
        model.to_str().unwrap(),
        "--task",
        "cheetah_run",
        "--fast",
        "--look",
        "fast",
        "--json",
        "--gif",
        gif.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["task"], "cheetah_run");
    assert_eq!(report["episodes"].as_array().unwrap().len(), 1);
    // 1000 control steps at action repeat 2 (the default for files without metadata).
    assert_eq!(report["ticks"], 500);
    let stages = common::stage_names(&report);
    assert_eq!(
        stages,
        [
            "render",
            "stack/convert",
            "infer",
            "actuate/step",
            "whole tick"
        ]
    );
    for s in report["stages"].as_array().unwrap() {
        assert_eq!(s["runs"], 500, "{s}");
        assert!(s["p50_ms"].as_f64().unwrap() <= s["max_ms"].as_f64().unwrap());
    }
    let r = report["episodes"][0].as_f64().unwrap();
    assert!((0.0..=1000.0).contains(&r), "return {r}");
    let gif_bytes = std::fs::read(&gif).unwrap();
    assert_eq!(&gif_bytes[..6], b"GIF89a");
    let _ = std::fs::remove_file(gif);
}

#[test]
fn a_policy_for_another_action_size_is_refused() {
    let model = reference_model("drqv2_actor_u8_a6.onnx");
    let out = run(&[
        "--model",
        model.to_str().unwrap(),
        "--task",
        "cartpole_swingup",
        "--fast",
    ]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("cartpole_swingup has 1 actuators, the policy outputs 6"),
        "{err}"
    );
}

#[test]
fn a_foreign_file_runs_once_its_task_is_named() {
    // The float32 reference model (one action) takes the frames as floats.
    let model = reference_model("drqv2_actor_f32_a1.onnx");
    let named = [
        "--model",
        model.to_str().unwrap(),
        "--task",
        "cartpole_swingup",
        "--fast",
        "--look",
        "fast",
    ];
    let out = run(&named);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = run(&["--model", model.to_str().unwrap(), "--fast"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--task"), "{err}");
}

fn shipped_state_policy() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../models/cartpole_swingup_state.onnx")
}

#[test]
fn a_trace_has_one_row_per_tick_with_its_timings() {
    let model = shipped_state_policy();
    let trace = std::env::temp_dir().join(format!("runtime-trace-{}.csv", std::process::id()));
    let out = run(&[
        "--model",
        model.to_str().unwrap(),
        "--hz",
        "1000",
        "--json",
        "--trace",
        trace.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["realtime"]["fifo_priority"], serde_json::Value::Null);
    let text = std::fs::read_to_string(&trace).unwrap();
    let _ = std::fs::remove_file(&trace);
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some("episode,tick,work_us,infer_us,lateness_us,overrun,skipped,version")
    );
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    // cartpole: 1000 control steps at the policy's action repeat 2.
    assert_eq!(rows.len(), 500);
    assert_eq!(rows.len() as u64, report["ticks"].as_u64().unwrap());
    let misses: f64 = rows.iter().map(|r| r[5]).sum();
    assert_eq!(misses as u64, report["deadline_misses"].as_u64().unwrap());
    for (i, r) in rows.iter().enumerate() {
        assert_eq!(r.len(), 8);
        assert_eq!(r[1] as usize, i, "tick column counts the ticks");
        assert!(r[3] <= r[2], "inference is part of the tick's work: {r:?}");
    }
}

#[test]
fn rt_mode_is_applied_or_refused_naming_the_capability() {
    let model = shipped_state_policy();
    let out = run(&[
        "--model",
        model.to_str().unwrap(),
        "--hz",
        "500",
        "--json",
        "--rt",
        "--rt-priority",
        "10",
        "--cpu",
        "0",
    ]);
    if out.status.success() {
        let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(report["realtime"]["fifo_priority"], 10);
        assert_eq!(report["realtime"]["memory_locked"], true);
        assert_eq!(report["realtime"]["cpu"], 0);
        assert_eq!(report["ticks"], 500);
    } else {
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.contains("CAP_SYS_NICE") || err.contains("CAP_IPC_LOCK"),
            "{err}"
        );
    }
}

#[test]
fn rt_options_are_checked_before_the_run() {
    let model = shipped_state_policy();
    let m = model.to_str().unwrap();
    let out = run(&["--model", m, "--fast", "--rt", "--rt-priority", "0"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("SCHED_FIFO priority 0 is outside 1..=99"),
        "{err}"
    );
    let out = run(&["--model", m, "--fast", "--rt-priority", "10"]);
    assert!(!out.status.success(), "--rt-priority needs --rt");
    assert!(String::from_utf8_lossy(&out.stderr).contains("--rt"));
}

/// `--watch`: a model file replaced during the run (atomically, by rename) becomes version 1
/// between two ticks; a replacement with another input is reported and not taken.
#[test]
fn a_replaced_model_file_is_taken_between_two_ticks_and_a_mismatched_one_is_not() {
    use common::onnx::{scratch, state_metadata, state_policy, write};
    let dir = scratch("run-watch");
    let version = |s: usize, w: f32| {
        state_policy(s, 1, w, Some(&state_metadata("cartpole_swingup", s, 1)), s)
    };
    let model = write(&dir, "policy.onnx", &version(5, 0.5));
    let trace = dir.join("trace.csv");
    // 125 ticks per episode (action repeat 8) at 40 Hz: ≈ 9.4 s for three episodes.
    let child = Command::new(env!("CARGO_BIN_EXE_runtime"))
        .args([
            "run",
            "--model",
            model.to_str().unwrap(),
            "--watch",
            "--hz",
            "40",
        ])
        .args([
            "--episodes",
            "3",
            "--json",
            "--trace",
            trace.to_str().unwrap(),
        ])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let replace = |name: &str, m: &tract_onnx::pb::ModelProto| {
        let staged = write(&dir, name, m);
        std::fs::rename(staged, &model).unwrap();
    };
    std::thread::sleep(std::time::Duration::from_secs(2));
    replace("next.onnx", &version(5, -0.5));
    std::thread::sleep(std::time::Duration::from_secs(3));
    replace("other.onnx", &version(6, 0.5));
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(
        stderr.contains("replaced; offered as version 1"),
        "{stderr}"
    );
    assert!(
        stderr.contains("not taken")
            && stderr.contains("policy version 2 refused: its input is f32[1, 6]"),
        "{stderr}"
    );
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["first_version"], 0);
    assert_eq!(report["last_version"], 1);
    assert_eq!(report["versions_taken"], 1);
    // The trace's version column: 0 up to one tick, 1 from the next tick to the end.
    let text = std::fs::read_to_string(&trace).unwrap();
    let versions: Vec<u64> = text
        .lines()
        .skip(1)
        .map(|l| l.rsplit(',').next().unwrap().parse().unwrap())
        .collect();
    assert_eq!(versions.len(), 375);
    let switch = versions
        .iter()
        .position(|&v| v == 1)
        .expect("version 1 taken");
    assert!(switch > 0, "version 0 ran first");
    assert!(versions[..switch].iter().all(|&v| v == 0));
    assert!(versions[switch..].iter().all(|&v| v == 1), "{versions:?}");
}
