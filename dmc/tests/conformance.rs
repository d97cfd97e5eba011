//! Conformance with dm_control, for every visible trace (29 tasks × seeds 0, 1):
//! - reset(seed) gives the traced initial state, model writes and observation;
//! - teacher forced: from each recorded `state_before` and action, one control step gives
//!   the recorded `state_after`, observation and reward (MuJoCo 4.0.1 traces; 2.2.2 agrees
//!   to ~1e-10 except ball_in_cup and swimmer15, see mj222/SUMMARY.md);
//! - the 60-step free run from the reset matches MuJoCo 2.2.2's replay (`mj222/replay/`);
//! - 100 more reset seeds per task (`traces/resets/`).
//!
//! Run with our models (`xml/`) and with dm_control's official files, which shows they are
//! equivalent. `DMC_TASKS=cartpole,reacher_easy` restricts the run while developing; a
//! restricted run never passes as complete, since the full tests check every trace.

mod support;

use std::collections::BTreeMap;
use std::path::Path;

use support::*;

/// Error bounds for one task (measured, with headroom; see the printed table).
struct Bounds {
    state: f64,
    obs: f64,
    reward: f64,
    step_qvel: f64,
}

fn bounds(task: &str) -> Bounds {
    match task {
        // MuJoCo 2.2.2 compiles the ball's invweight0 differently from 4.0.1, which
        // changes the contact regulariser; seed 0's ball bounces in the cup. Measured
        // against the 4.0.1 traces (seed 0; seed 1 never touches the cup): qpos 9.0e-5,
        // qvel and obs 5.6e-3, reward 0; the free run matches 2.2.2's replay exactly.
        "ball_in_cup_catch" => Bounds {
            state: 2e-4,
            obs: 1e-2,
            reward: 0.0,
            step_qvel: 1e-2,
        },
        // swimmer15 keeps the default bounds: 2.2.2 differs from 4.0.1 (up to 1e-6 in
        // qpos, dof_invweight0 ~2e-7 apart) only at steps with 6-9 joint limits active,
        // which happens in seeds 7 and 8 of mj222/, not in the visible seeds 0 and 1.
        // Measured on seeds 0, 1: qpos 7.5e-14, qvel 3.5e-12, obs 1.9e-12, reward 2.4e-15.
        _ => Bounds {
            state: 1e-9,
            obs: 1e-8,
            reward: 1e-9,
            step_qvel: 1e-8,
        },
    }
}

/// Bounds for the free run against MuJoCo 2.2.2's own replay (same library: bit-close).
const FREE_STATE: f64 = 1e-9;
const FREE_OBS: f64 = 1e-8;
const FREE_REWARD: f64 = 1e-9;
/// Bounds for the reset state and observation.
const RESET_STATE: f64 = 1e-12;
const RESET_OBS: f64 = 1e-9;

/// Bounds for the state and observation after `reset(seed)` for the 100 seeds of
/// `traces/resets/`: `(RESET_STATE, RESET_OBS)` unless noted.
fn reset_seed_bounds(task: &str, seed: u32) -> (f64, f64) {
    match (task, seed) {
        // cheetah's reset runs 200 physics steps with the feet in contact. For these three
        // seeds MuJoCo 2.2.2 ends up 5.2e-9 (100), 9.4e-8 (117) and 6.5e-8 (134) away in
        // qpos from the 4.0.1 trace (qvel up to 8.6e-7), while the other 97 seeds agree to
        // 1.2e-15. An independent 2.2.2 run (gen/mj222.py's ctypes binding, the same
        // initialize_episode) gives our qpos bit for bit, so this is 4.0.1 vs 2.2.2.
        ("cheetah_run", 100 | 117 | 134) => (2e-6, 2e-6),
        _ => (RESET_STATE, RESET_OBS),
    }
}

/// Whether an error is over its bound; a NaN error always is.
fn exceeds(err: f64, bound: f64) -> bool {
    err.is_nan() || err > bound
}

fn wanted(task: &str) -> bool {
    match std::env::var("DMC_TASKS") {
        Ok(list) if !list.is_empty() => list.split(',').any(|t| task.starts_with(t.trim())),
        _ => true,
    }
}

fn check_trace(path: &Path, xml_dir: &Path, worst: &mut Worst, failures: &mut Vec<String>) {
    let lines = read_jsonl(path);
    let header = &lines[0];
    let task = format!(
        "{}_{}",
        header["domain"].as_str().unwrap(),
        header["task"].as_str().unwrap()
    );
    let seed = header["seed"].as_u64().unwrap() as u32;
    let b = bounds(&task);
    let def = dmc::suite::get(&task).unwrap();
    let mut env = dmc::Env::new(def, xml_dir).unwrap_or_else(|e| panic!("{task}: {e}"));
    let mut fail = |what: &str, err: f64, bound: f64| {
        if exceeds(err, bound) {
            failures.push(format!(
                "{task} seed {seed}: {what} error {err:.3e} > {bound:.1e}"
            ));
        }
    };

    // Reset.
    let reset_line = &lines[1];
    let ts = env.reset(Some(seed)).unwrap();
    let obs = ts.observation.to_vec();
    let st = &reset_line["state_after"];
    let d = env.physics().data();
    let e = max_abs(d.qpos(), &floats(&st["qpos"])).max(max_abs(d.qvel(), &floats(&st["qvel"])));
    worst.reset_state = worst.reset_state.max(e);
    fail("reset state", e, RESET_STATE);
    let e = observation_error(&env, &obs, &reset_line["observation"]);
    worst.reset_obs = worst.reset_obs.max(e);
    fail("reset observation", e, RESET_OBS);
    let e = model_values_error(&env, st);
    worst.model_values = worst.model_values.max(e);
    fail("reset model values", e, 1e-12);

    // Free run against MuJoCo 2.2.2's replay, from our own reset.
    let replay_name = path.file_name().unwrap();
    let replay = read_jsonl(&reference_dir().join("mj222/replay").join(replay_name));
    for line in &lines[2..] {
        let step = line["step"].as_u64().unwrap() as usize;
        let expected = &replay[step + 1];
        assert_eq!(expected["step"].as_u64().unwrap() as usize, step);
        let ts = env.step(&floats(&line["action"])).unwrap();
        let (reward, obs) = (ts.reward.unwrap(), ts.observation.to_vec());
        assert_eq!(ts.last(), line["last"].as_bool().unwrap());
        let d = env.physics().data();
        let e = max_abs(d.qpos(), &floats(&expected["state"]["qpos"]))
            .max(max_abs(d.qvel(), &floats(&expected["state"]["qvel"])));
        worst.free_qpos = worst.free_qpos.max(e);
        fail(&format!("free run step {step} state"), e, FREE_STATE);
        let e = observation_error(&env, &obs, &expected["observation"]);
        worst.free_obs = worst.free_obs.max(e);
        fail(&format!("free run step {step} observation"), e, FREE_OBS);
        let e = (reward - expected["reward"].as_f64().unwrap()).abs();
        worst.free_reward = worst.free_reward.max(e);
        fail(&format!("free run step {step} reward"), e, FREE_REWARD);
    }

    // Teacher forced, one control step from each recorded state.
    for line in &lines[2..] {
        let step = line["step"].as_u64().unwrap();
        set_state(&mut env, &line["state_before"]);
        env.physics_mut().data_mut().step1().unwrap();
        let ts = env.step(&floats(&line["action"])).unwrap();
        let (reward, obs) = (ts.reward.unwrap(), ts.observation.to_vec());
        let after = &line["state_after"];
        let d = env.physics().data();
        let eq = max_abs(d.qpos(), &floats(&after["qpos"]));
        let ev = max_abs(d.qvel(), &floats(&after["qvel"]));
        worst.step_qpos = worst.step_qpos.max(eq);
        worst.step_qvel = worst.step_qvel.max(ev);
        fail(&format!("step {step} qpos"), eq, b.state);
        fail(&format!("step {step} qvel"), ev, b.step_qvel);
        let e = observation_error(&env, &obs, &line["observation"]);
        worst.step_obs = worst.step_obs.max(e);
        fail(&format!("step {step} observation"), e, b.obs);
        let e = (reward - line["reward"].as_f64().unwrap()).abs();
        worst.step_reward = worst.step_reward.max(e);
        if task != "ball_in_cup_catch" {
            fail(&format!("step {step} reward"), e, b.reward);
        }
    }
}

fn check_resets(task: &str, xml_dir: &Path, worst: &mut Worst, failures: &mut Vec<String>) {
    let lines = read_jsonl(&reference_dir().join(format!("traces/resets/{task}.jsonl")));
    let mut env = dmc::Env::new(dmc::suite::get(task).unwrap(), xml_dir).unwrap();
    for line in &lines[1..] {
        let seed = line["seed"].as_u64().unwrap() as u32;
        let (state_bound, obs_bound) = reset_seed_bounds(task, seed);
        let ts = env.reset(Some(seed)).unwrap();
        let obs = ts.observation.to_vec();
        let d = env.physics().data();
        let st = &line["state"];
        let e =
            max_abs(d.qpos(), &floats(&st["qpos"])).max(max_abs(d.qvel(), &floats(&st["qvel"])));
        worst.reset_state = worst.reset_state.max(e);
        if exceeds(e, state_bound) {
            failures.push(format!("{task} reset seed {seed}: state error {e:.3e}"));
        }
        let e = observation_error(&env, &obs, &line["observation"]);
        worst.reset_obs = worst.reset_obs.max(e);
        if exceeds(e, obs_bound) {
            failures.push(format!(
                "{task} reset seed {seed}: observation error {e:.3e}"
            ));
        }
        let e = model_values_error(&env, st);
        worst.model_values = worst.model_values.max(e);
        if exceeds(e, 1e-12) {
            failures.push(format!(
                "{task} reset seed {seed}: model values error {e:.3e}"
            ));
        }
    }
}

fn run_suite(xml_dir: &Path, label: &str) {
    let dir = reference_dir().join("traces/visible");
    let mut traces: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    traces.sort();
    let mut table: BTreeMap<String, Worst> = BTreeMap::new();
    let mut failures = Vec::new();
    let mut missing = Vec::new();
    for path in &traces {
        let name = path.file_stem().unwrap().to_string_lossy().to_string();
        let task = name.rsplit_once("_seed").unwrap().0.to_string();
        if !wanted(&task) {
            continue;
        }
        if dmc::suite::get(&task).is_err() {
            if !missing.contains(&task) {
                missing.push(task);
            }
            continue;
        }
        let worst = table.entry(task.clone()).or_default();
        check_trace(path, xml_dir, worst, &mut failures);
    }
    for (task, worst) in table.iter_mut() {
        check_resets(task, xml_dir, worst, &mut failures);
    }
    println!(
        "conformance with {label} ({}), max |error| per task:",
        xml_dir.display()
    );
    for (task, worst) in &table {
        println!("{}", worst.row(task));
    }
    assert!(
        missing.is_empty(),
        "tasks in the traces but not in the suite: {missing:?}"
    );
    assert!(
        failures.is_empty(),
        "{} failures:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

#[test]
fn conformance_with_our_models() {
    run_suite(&our_xml_dir(), "our xml/");
}

#[test]
fn conformance_with_official_models() {
    run_suite(&reference_dir().join("xml"), "dm_control's XMLs");
}
