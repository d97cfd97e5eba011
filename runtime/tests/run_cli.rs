//! `runtime run` end to end: a foreign DrQ-v2 actor driving a simulated DMC task.
#![cfg(feature = "sim")]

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
