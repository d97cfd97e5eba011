//! `runtime run --follow`: the policy versions a learner publishes on a real `redis-server`
//! are taken between two ticks, numbered as the learner numbers them; one with another
//! contract is refused and the loop keeps its version; a broker restarted mid-run (its data
//! gone) is followed again once a learner publishes there; without its broker the loop runs
//! on its file and ends as it would.

// The runtime's test helpers (ONNX builders, scratch directories), shared with its own tests.
#[path = "../../runtime/tests/common/mod.rs"]
mod common;
// The trainer tests' redis-server on a free loopback port (`connection` serves those tests).
#[path = "../../trainer/tests/common/redis_server.rs"]
#[allow(dead_code)]
mod redis_server;

use std::process::{Command, Stdio};
use std::time::Duration;

use acting::obs_shape::ObsShape;
use broker::learner::{LearnerBroker, RunDescription};
use broker::setup::ActorSetup;
use broker::wire::RunShape;
use common::onnx::{scratch, state_metadata, state_policy, write};
use prost::Message;
use redis_server::RedisServer;

/// A state cartpole_swingup policy of `s` inputs whose weights are all `w`.
fn version(s: usize, w: f32) -> tract_onnx::pb::ModelProto {
    state_policy(s, 1, w, Some(&state_metadata("cartpole_swingup", s, 1)), s)
}

/// A learner's side of a state cartpole_swingup run on `url` (what `trainer train --broker`
/// publishes before its first policy version).
fn learner(url: &str) -> LearnerBroker {
    let shape = RunShape {
        run: "cartpole_swingup/20261224_120000_s1".into(),
        task: "cartpole_swingup".into(),
        layout: ObsShape::State { dim: 5 },
        action_dim: 1,
    };
    let description = RunDescription {
        config_toml: String::new(),
        actor: ActorSetup {
            task: "cartpole_swingup".into(),
            obs: "state".into(),
            frame_stack: 1,
            action_repeat: 8,
            stddev_schedule: "0.2".into(),
            seed_steps: 0,
            seed: 1,
        },
    };
    LearnerBroker::open(url, shape, description, None).expect("the learner's side opens")
}

/// `runtime run` of `model` following `url` (reading the version every 0.1 s), with `extra`
/// flags: 125 ticks per episode (action repeat 8) at 40 Hz, ≈ 9.4 s for three episodes.
fn following_loop(model: &std::path::Path, url: &str, extra: &[&str]) -> std::process::Child {
    Command::new(env!("CARGO_BIN_EXE_runtime"))
        .args(["run", "--model", model.to_str().unwrap()])
        .args(["--follow", url, "--follow-every", "0.1"])
        .args(["--hz", "40", "--episodes", "3", "--json"])
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// The trace's version column.
fn trace_versions(path: &std::path::Path) -> Vec<u64> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| l.rsplit(',').next().unwrap().parse().unwrap())
        .collect()
}

#[test]
fn published_versions_are_taken_between_two_ticks_and_a_mismatched_one_is_not() {
    let server = RedisServer::start("runtime-follow", None);
    let mut broker = learner(&server.url());
    let dir = scratch("run-follow");
    let model = write(&dir, "policy.onnx", &version(5, 0.5));
    let trace = dir.join("trace.csv");
    let child = following_loop(&model, &server.url(), &["--trace", trace.to_str().unwrap()]);
    std::thread::sleep(Duration::from_secs(2));
    broker
        .publish_policy(250, &version(5, -0.5).encode_to_vec())
        .unwrap();
    std::thread::sleep(Duration::from_secs(3));
    broker
        .publish_policy(500, &version(6, 0.5).encode_to_vec())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(
        stderr.contains("--follow: following run cartpole_swingup/20261224_120000_s1"),
        "{stderr}"
    );
    assert!(stderr.contains("--follow: offered version 250"), "{stderr}");
    assert!(
        stderr.contains("version 500 not taken")
            && stderr.contains("policy version 500 refused: its input is f32[1, 6]"),
        "{stderr}"
    );
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["first_version"], 0);
    assert_eq!(report["last_version"], 250);
    assert_eq!(report["versions_taken"], 1);
    // Version 0 (the file) up to one tick, the learner's 250 from the next tick to the end.
    let versions = trace_versions(&trace);
    assert_eq!(versions.len(), 375);
    let switch = versions
        .iter()
        .position(|&v| v == 250)
        .expect("version 250 taken");
    assert!(switch > 0, "the file's version ran first");
    assert!(versions[..switch].iter().all(|&v| v == 0));
    assert!(versions[switch..].iter().all(|&v| v == 250), "{versions:?}");
}

#[test]
fn a_broker_restarted_mid_run_is_followed_again() {
    let mut server = RedisServer::start("runtime-follow-restart", None);
    let mut broker = learner(&server.url());
    let dir = scratch("run-follow-restart");
    let model = write(&dir, "policy.onnx", &version(5, 0.5));
    let child = following_loop(&model, &server.url(), &[]);
    std::thread::sleep(Duration::from_secs(2));
    broker
        .publish_policy(250, &version(5, -0.5).encode_to_vec())
        .unwrap();
    std::thread::sleep(Duration::from_secs(1));
    // The broker restarts empty; the learner comes back and publishes again.
    drop(broker);
    server.restart();
    std::thread::sleep(Duration::from_secs(1));
    let mut broker = learner(&server.url());
    broker
        .publish_policy(400, &version(5, 0.25).encode_to_vec())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["last_version"], 400, "{stderr}");
    assert_eq!(report["versions_taken"], 2, "{stderr}");
}

#[test]
fn without_its_broker_the_loop_runs_on_its_file() {
    // Nothing listens on this port.
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .unwrap();
    let dir = scratch("run-follow-no-broker");
    let model = write(&dir, "policy.onnx", &version(5, 0.5));
    let started = std::time::Instant::now();
    let out = Command::new(env!("CARGO_BIN_EXE_runtime"))
        .args(["run", "--model", model.to_str().unwrap()])
        .args(["--follow", &format!("redis://127.0.0.1:{port}/0")])
        .args(["--fast", "--episodes", "1", "--json"])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["last_version"], 0);
    assert_eq!(report["versions_taken"], 0);
    // The follower's wait for the broker ends with the loop, not after its 30 s.
    assert!(
        started.elapsed() < Duration::from_secs(20),
        "took {:?}: {stderr}",
        started.elapsed()
    );
}
