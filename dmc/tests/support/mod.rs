//! Shared by the conformance tests: golden-data paths, JSON helpers, error tracking.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

use serde_json::Value;

/// `../shared/dmc-reference` beside the repository.
pub fn reference_dir() -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/dmc-reference");
    assert!(
        dir.is_dir(),
        "golden data not found at {}: the tests need ../shared beside the repository",
        dir.display()
    );
    dir.canonicalize().unwrap()
}

/// Our own models.
pub fn our_xml_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../xml")
}

/// Reads a JSON-lines file.
pub fn read_jsonl(path: &Path) -> Vec<Value> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// A JSON array of numbers (or a number) as f64s.
pub fn floats(v: &Value) -> Vec<f64> {
    match v {
        Value::Array(a) => a.iter().flat_map(floats).collect(),
        Value::Number(n) => vec![n.as_f64().unwrap()],
        other => panic!("not a number or array: {other}"),
    }
}

/// Max |a - b| over two equally long vectors; a length mismatch is infinite.
pub fn max_abs(a: &[f64], b: &[f64]) -> f64 {
    if a.len() != b.len() {
        return f64::INFINITY;
    }
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// Writes a recorded trace state into the env's physics: model values, qpos, qvel,
/// act, ctrl, qacc_warmstart and time (as check_mj222.py's `set_state`).
pub fn set_state(env: &mut dmc::Env, state: &Value) {
    let physics = env.physics_mut();
    physics.data_mut().reset().unwrap();
    if let Some(model) = state["model"].as_object() {
        let m = physics.model_mut().unwrap();
        for (key, value) in model {
            let (field, name) = key.trim_end_matches(']').split_once('[').unwrap();
            m.set_row(field, name, &floats(value)).unwrap();
        }
    }
    let d = physics.data_mut();
    d.set_qpos(&floats(&state["qpos"])).unwrap();
    d.set_qvel(&floats(&state["qvel"])).unwrap();
    d.act_mut().copy_from_slice(&floats(&state["act"]));
    d.set_ctrl(&floats(&state["ctrl"])).unwrap();
    d.qacc_warmstart_mut()
        .copy_from_slice(&floats(&state["qacc_warmstart"]));
    d.set_time(state["time"].as_f64().unwrap());
}

/// Max error over the named observation entries of a trace line.
pub fn observation_error(env: &dmc::Env, ours: &[f64], expected: &Value) -> f64 {
    let spec = env.observation_spec();
    let expected = expected.as_object().unwrap();
    assert_eq!(
        spec.entries.iter().map(|e| e.name).collect::<Vec<_>>(),
        expected.keys().map(String::as_str).collect::<Vec<_>>(),
        "{}: observation entries or their order differ",
        env.name()
    );
    spec.entries
        .iter()
        .map(|e| {
            max_abs(
                spec.slice(ours, e.name).unwrap(),
                &floats(&expected[e.name]),
            )
        })
        .fold(0.0, f64::max)
}

/// The model values a trace state records, read back from the env.
pub fn model_values_error(env: &dmc::Env, state: &Value) -> f64 {
    let Some(model) = state["model"].as_object() else {
        return 0.0;
    };
    let m = env.physics().model();
    let mut worst: f64 = 0.0;
    for (key, value) in model {
        let (field, name) = key.trim_end_matches(']').split_once('[').unwrap();
        let expected = floats(value);
        let (kind, width) = match field {
            "geom_pos" | "geom_size" => (mujoco::ObjKind::Geom, 3),
            "geom_rgba" => (mujoco::ObjKind::Geom, 4),
            "site_pos" | "site_size" => (mujoco::ObjKind::Site, 3),
            "site_rgba" => (mujoco::ObjKind::Site, 4),
            "body_pos" => (mujoco::ObjKind::Body, 3),
            "body_quat" => (mujoco::ObjKind::Body, 4),
            "light_pos" => (mujoco::ObjKind::Light, 3),
            "dof_damping" => (mujoco::ObjKind::Joint, 1),
            other => panic!("trace records an unknown model field {other}"),
        };
        let id = m.id(kind, name).unwrap();
        let ours: Vec<f64> = match field {
            "geom_pos" => m.geom_pos()[id * 3..id * 3 + 3].to_vec(),
            "geom_size" => m.geom_size()[id * 3..id * 3 + 3].to_vec(),
            "geom_rgba" => m.geom_rgba()[id * 4..id * 4 + 4]
                .iter()
                .map(|&x| x as f64)
                .collect(),
            "site_pos" => m.site_pos()[id * 3..id * 3 + 3].to_vec(),
            "site_size" => m.site_size()[id * 3..id * 3 + 3].to_vec(),
            "site_rgba" => m.site_rgba()[id * 4..id * 4 + 4]
                .iter()
                .map(|&x| x as f64)
                .collect(),
            "body_pos" => m.body_pos()[id * 3..id * 3 + 3].to_vec(),
            "body_quat" => m.body_quat()[id * 4..id * 4 + 4].to_vec(),
            "light_pos" => m.light_pos()[id * 3..id * 3 + 3].to_vec(),
            _ => vec![m.dof_damping()[m.jnt_dofadr()[id] as usize]],
        };
        // rgba is float32 in MuJoCo: compare at float32 precision.
        let scale = if field.ends_with("rgba") { 1e-7 } else { 0.0 };
        let err = max_abs(&ours, &expected) - scale;
        assert_eq!(ours.len(), width);
        worst = worst.max(err.max(0.0));
    }
    worst
}

/// Worst errors seen for one task, by quantity.
#[derive(Debug, Default, Clone)]
pub struct Worst {
    pub reset_state: f64,
    pub reset_obs: f64,
    pub model_values: f64,
    pub step_qpos: f64,
    pub step_qvel: f64,
    pub step_obs: f64,
    pub step_reward: f64,
    pub free_qpos: f64,
    pub free_obs: f64,
    pub free_reward: f64,
}

impl Worst {
    pub fn row(&self, name: &str) -> String {
        format!(
            "{name:28} reset {:8.1e} obs {:8.1e} model {:8.1e} | step qpos {:8.1e} qvel {:8.1e} obs {:8.1e} rew {:8.1e} | free qpos {:8.1e} obs {:8.1e} rew {:8.1e}",
            self.reset_state,
            self.reset_obs,
            self.model_values,
            self.step_qpos,
            self.step_qvel,
            self.step_obs,
            self.step_reward,
            self.free_qpos,
            self.free_obs,
            self.free_reward
        )
    }
}
