//! `Policy::set_intra_threads`: a team of threads on one observation gives the very bits of
//! one thread on every reference model and on the shipped policies, for many observations in
//! a row (the team's threads reused), and what cannot be done is refused with the reason.

mod common;

use runtime::{EngineChoice, LoadOptions, Policy, RuntimeError};

fn load(path: &std::path::Path, engine: EngineChoice) -> Policy {
    let opts = LoadOptions {
        engine,
        ..LoadOptions::default()
    };
    Policy::load_with(path, &opts).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn shipped(name: &str) -> std::path::PathBuf {
    std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../models")
        .join(name)
}

#[test]
fn two_threads_give_the_bits_of_one_on_every_reference_model() {
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    if threads < 2 {
        eprintln!("one CPU: nothing to share out");
        return;
    }
    for r in common::references() {
        let mut one = load(&r.model, EngineChoice::Auto);
        if one.model().program().is_none() {
            continue; // runs on tract: refused below
        }
        let mut team = load(&r.model, EngineChoice::Auto);
        team.set_intra_threads(2).unwrap();
        assert_eq!(team.intra_threads(), 2);
        for i in 0..r.obs_count {
            // Bytes for every model (a float model takes them as floats).
            let want = one.act(r.obs(i)).unwrap().to_vec();
            let got = team.act(r.obs(i)).unwrap();
            assert_eq!(got, want, "{} observation {i}", r.model.display());
        }
    }
}

#[test]
fn the_shipped_pixel_policy_gives_the_same_actions_on_a_team() {
    if std::thread::available_parallelism().map_or(1, |n| n.get()) < 2 {
        return;
    }
    let path = shipped("cartpole_balance_pixels.onnx");
    let mut one = load(&path, EngineChoice::Native);
    let mut team = load(&path, EngineChoice::Native);
    team.set_intra_threads(2).unwrap();
    let n = one.info().obs_len();
    let mut seed = 7u32;
    for _ in 0..50 {
        let obs: Vec<u8> = (0..n)
            .map(|_| {
                seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                (seed >> 24) as u8
            })
            .collect();
        let want = one.act(obs.as_slice()).unwrap().to_vec();
        assert_eq!(team.act(obs.as_slice()).unwrap(), want);
    }
    // Back to one thread.
    team.set_intra_threads(1).unwrap();
    assert_eq!(team.intra_threads(), 1);
}

#[test]
fn what_a_team_cannot_do_is_refused_with_the_reason() {
    let path = shipped("cartpole_balance_pixels.onnx");
    let mut policy = load(&path, EngineChoice::Native);
    let e = policy.set_intra_threads(0).unwrap_err();
    assert!(
        matches!(e, RuntimeError::IntraThreads { threads: 0, .. }),
        "{e}"
    );
    let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
    let e = policy.set_intra_threads(cpus + 1).unwrap_err().to_string();
    assert!(e.contains("may use") && e.contains("CPU"), "{e}");
    let mut on_tract = load(&path, EngineChoice::Tract);
    let e = on_tract.set_intra_threads(2).unwrap_err().to_string();
    assert!(e.contains("tract"), "{e}");
    assert_eq!(on_tract.intra_threads(), 1);
}
