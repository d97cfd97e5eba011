//! `runtime infer` reads the observation file in the model's own input type unless told
//! otherwise: f32 state observations are not misread as bytes.

// The runtime's test helpers (ONNX builders, scratch directories), shared with its own tests.
#[path = "../../runtime/tests/common/mod.rs"]
mod common;

use common::onnx::*;
use std::process::Command;

fn infer(model: &std::path::Path, obs: &std::path::Path, extra: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_runtime"))
        .args(["infer", "--model", model.to_str().unwrap()])
        .args(["--obs", obs.to_str().unwrap(), "--count", "2"])
        .args(extra)
        .output()
        .expect("runtime runs")
}

fn actions(out: &std::process::Output) -> Vec<Vec<f32>> {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

#[test]
fn a_float_model_reads_f32_observations_by_default() {
    let dir = scratch("infer-f32");
    // action = tanh(0.5 · Σ obs + 0.1), one action from three state values.
    let meta = state_metadata("cartpole_balance", 3, 1);
    let model = write(&dir, "lin.onnx", &state_policy(3, 1, 0.5, Some(&meta), 3));
    let observations = [[0.1f32, 0.2, 0.3], [-1.0, 0.5, -2.5]];
    let obs = dir.join("obs.f32");
    let bytes: Vec<u8> = observations
        .iter()
        .flatten()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    std::fs::write(&obs, bytes).unwrap();

    let expected: Vec<f32> = observations
        .iter()
        .map(|o| (0.5 * o.iter().sum::<f32>() + 0.1).tanh())
        .collect();
    for extra in [&[][..], &["--obs-type", "f32"][..]] {
        let got = actions(&infer(&model, &obs, extra));
        assert_eq!(got.len(), 2, "{extra:?}");
        for (g, e) in got.iter().zip(&expected) {
            assert!((g[0] - e).abs() < 1e-6, "{extra:?}: {g:?} vs {e}");
        }
    }

    // Told that the file holds bytes, it reads 3 bytes per observation and converts them.
    let got = actions(&infer(&model, &obs, &["--obs-type", "u8"]));
    let raw = std::fs::read(&obs).unwrap();
    let as_bytes = (0.5 * raw[..3].iter().map(|&b| b as f32).sum::<f32>() + 0.1).tanh();
    assert!((got[0][0] - as_bytes).abs() < 1e-6, "{got:?}");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_short_file_is_refused_with_the_sizes() {
    let dir = scratch("infer-short");
    let meta = state_metadata("cartpole_balance", 3, 1);
    let model = write(&dir, "lin.onnx", &state_policy(3, 1, 0.5, Some(&meta), 3));
    let obs = dir.join("obs.f32");
    // Two f32 observations need 24 bytes; 12 bytes would have passed as u8.
    std::fs::write(&obs, [0u8; 12]).unwrap();
    let out = infer(&model, &obs, &[]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("holds 12 bytes") && err.contains("need 24"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(dir);
}
