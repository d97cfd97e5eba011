//! Shared helpers for the integration tests: the reference models in `../shared`.
#![allow(dead_code)]

use std::path::PathBuf;

/// `../shared/onnx-reference` beside the workspace (or inside it).
pub fn reference_dir() -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/onnx-reference");
    let alt = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/onnx-reference");
    for d in [&dir, &alt] {
        if d.join("manifest.json").is_file() {
            return d.clone();
        }
    }
    panic!(
        "reference models not found at {} (nor {}): the tests need the shared/ folder beside \
         the repository (shared/onnx-reference/manifest.json)",
        dir.display(),
        alt.display()
    );
}

/// One entry of `manifest.json`.
pub struct Reference {
    pub model: PathBuf,
    pub input_is_u8: bool,
    pub obs: Vec<u8>,
    pub obs_count: usize,
    pub expected: Vec<f32>,
    pub action_dim: usize,
}

impl Reference {
    pub fn obs(&self, i: usize) -> &[u8] {
        let n = self.obs.len() / self.obs_count;
        &self.obs[i * n..(i + 1) * n]
    }
    pub fn expected(&self, i: usize) -> &[f32] {
        &self.expected[i * self.action_dim..(i + 1) * self.action_dim]
    }
}

pub fn references() -> Vec<Reference> {
    let dir = reference_dir();
    let text = std::fs::read_to_string(dir.join("manifest.json")).expect("read manifest.json");
    let manifest: serde_json::Value = serde_json::from_str(&text).expect("parse manifest.json");
    manifest
        .as_array()
        .expect("manifest is a list")
        .iter()
        .map(|m| {
            let s = |k: &str| {
                m[k].as_str()
                    .unwrap_or_else(|| panic!("manifest field {k}"))
                    .to_string()
            };
            let shape = |k: &str| -> Vec<usize> {
                m[k].as_array()
                    .unwrap()
                    .iter()
                    .map(|v| v.as_u64().unwrap() as usize)
                    .collect()
            };
            let obs = std::fs::read(dir.join(s("observations"))).expect("read observations");
            let raw = std::fs::read(dir.join(s("expected"))).expect("read expected outputs");
            let expected: Vec<f32> = raw
                .chunks_exact(4)
                .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                .collect();
            let obs_shape = shape("observations_shape");
            let exp_shape = shape("expected_shape");
            assert_eq!(
                obs.len(),
                obs_shape.iter().product::<usize>(),
                "observation file size"
            );
            assert_eq!(
                expected.len(),
                exp_shape.iter().product::<usize>(),
                "expected file size"
            );
            Reference {
                model: dir.join(s("model")),
                input_is_u8: s("input_dtype") == "uint8",
                obs,
                obs_count: obs_shape[0],
                expected,
                action_dim: exp_shape[1],
            }
        })
        .collect()
}

pub mod onnx;

/// The stage names of a `runtime run --json` report, in table order.
pub fn stage_names(report: &serde_json::Value) -> Vec<&str> {
    report["stages"]
        .as_array()
        .expect("a report has stages")
        .iter()
        .map(|s| s["name"].as_str().expect("a stage has a name"))
        .collect()
}
