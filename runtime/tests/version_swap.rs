//! New policy versions for a running policy ([`Policy::updater`]): the next action after an
//! offer is the new version's, from another thread too; a version with another contract is
//! refused with the reason and the old one acts on; offers the loop never took and versions
//! it replaced are freed; an updater whose policy is gone says so.

mod common;

use std::sync::Arc;

use common::onnx::*;
use prost::Message;
use runtime::{LoadOptions, Policy, RuntimeError};

const S: usize = 5;
const A: usize = 2;

/// The state policy `tanh(obs · w + 0.1)` for `task` with `s` state values and A actions.
fn linear(task: &str, s: usize, w: f32) -> Policy {
    let meta = state_metadata(task, s, A);
    let bytes = state_policy(s, A, w, Some(&meta), s).encode_to_vec();
    Policy::load_bytes(
        &bytes,
        format!("{task}, S = {s}, w = {w}"),
        &LoadOptions::default(),
    )
    .unwrap()
}

/// A version of the running policy's contract: cartpole_balance, S = 5, A = 2.
fn version(w: f32) -> Policy {
    linear("cartpole_balance", S, w)
}

/// Whether `action`'s first value is version `w`'s on `obs` (to float rounding: the engine
/// sums in its own order).
fn is_version(w: f32, obs: &[f32], action: &[f32]) -> bool {
    let expected = (obs.iter().sum::<f32>() * w + 0.1).tanh();
    (action[0] - expected).abs() < 1e-6
}

#[test]
fn the_next_action_after_an_offer_is_the_new_versions() {
    let obs = [0.3f32, -0.1, 0.2, 0.05, 0.4];
    let mut running = version(0.5);
    running.set_version(6);
    let updater = running.updater();
    assert_eq!(updater.running_version(), 6);
    assert!(is_version(0.5, &obs, running.act(&obs).unwrap()));

    // Offered from another thread, taken at the next action.
    let offering = updater.clone();
    std::thread::spawn(move || offering.offer(version(-0.25), 7).unwrap())
        .join()
        .unwrap();
    assert!(updater.is_pending());
    assert_eq!(
        running.version(),
        6,
        "nothing changes before the next action"
    );
    assert!(is_version(-0.25, &obs, running.act(&obs).unwrap()));
    assert_eq!(running.version(), 7);
    assert_eq!(updater.running_version(), 7);
    assert!(!updater.is_pending());

    // Two offers before an action: the newest wins.
    updater.offer(version(1.0), 8).unwrap();
    updater.offer(version(2.0), 9).unwrap();
    assert!(is_version(2.0, &obs, running.act(&obs).unwrap()));
    assert_eq!(running.version(), 9);
}

#[test]
fn a_version_with_another_contract_is_refused_and_the_old_one_acts_on() {
    let obs = [0.1f32; S];
    let mut running = version(0.5);
    let updater = running.updater();
    let other_task = linear("cartpole_swingup", S, 0.5);
    let other_shape = linear("cartpole_balance", S + 1, 0.5);
    for (policy, needle) in [
        (
            other_task,
            "it is for task cartpole_swingup, the running policy for cartpole_balance",
        ),
        (
            other_shape,
            "its input is f32[1, 6], the running policy's f32[1, 5]",
        ),
    ] {
        let err = updater.offer(policy, 3).unwrap_err();
        assert!(
            matches!(err, RuntimeError::VersionRefused { version: 3, .. }),
            "{err:?}"
        );
        let text = err.to_string();
        assert!(text.contains(needle), "{text}");
        assert!(text.contains("keeps the version it has"), "{text}");
        assert!(!updater.is_pending());
        assert!(is_version(0.5, &obs, running.act(&obs).unwrap()));
        assert_eq!(running.version(), 0);
    }
}

#[test]
fn replaced_and_never_taken_versions_are_freed_and_a_gone_policy_is_said() {
    let obs = [0.2f32; S];
    let mut running = version(0.5);
    let updater = running.updater();
    let first = version(1.0);
    let first_model = Arc::clone(first.model());
    updater.offer(first, 1).unwrap();
    running.act(&obs).unwrap();
    let second = version(2.0);
    let second_model = Arc::clone(second.model());
    updater.offer(second, 2).unwrap();
    // Never taken: the next offer frees it.
    updater.offer(version(3.0), 3).unwrap();
    assert_eq!(
        Arc::strong_count(&second_model),
        1,
        "the untaken offer is freed"
    );
    running.act(&obs).unwrap();
    // Version 1 was replaced by version 3; `collect` frees it off the control thread.
    assert_eq!(Arc::strong_count(&first_model), 2, "held until collected");
    updater.collect();
    assert_eq!(Arc::strong_count(&first_model), 1, "collected");
    assert_eq!(running.version(), 3);

    // Gone is gone, however many updaters are left.
    let another = updater.clone();
    drop(running);
    let err = updater.offer(version(4.0), 4).unwrap_err();
    drop(another);
    assert!(
        err.to_string()
            .contains("the policy it was offered to is gone"),
        "{err}"
    );
}
