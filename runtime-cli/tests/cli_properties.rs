//! Every flag of every `runtime` subcommand that takes a value, given NaN, ±inf, 0, −1, 1e300,
//! u64::MAX, i64::MIN and seeded huge or tiny numbers, exits 0 or with a clear error: never a
//! panic, an abort or a hang (`fuzzkit::cli`; flags read from each subcommand's `--help`, so
//! a new flag is probed without touching this test). `D3RQ_CLI_SEED` picks other random values.

// The runtime's test helpers (ONNX builders, scratch directories), shared with its own tests.
#[path = "../../runtime/tests/common/mod.rs"]
mod common;

use fuzzkit::cli::{self, CaseLimits, CliTarget, Tally};
use std::path::PathBuf;
use std::time::Duration;

fn s(v: &[&str]) -> Vec<String> {
    v.iter().map(|x| x.to_string()).collect()
}

#[test]
fn no_value_of_any_flag_panics_aborts_or_hangs() {
    let seed: u64 = std::env::var("D3RQ_CLI_SEED")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(20261220);
    let dir = common::onnx::scratch("cli-properties");
    let model = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../models/cartpole_swingup_state.onnx")
        .to_str()
        .unwrap()
        .to_string();
    let obs = dir.join("obs.f32");
    std::fs::write(&obs, [0u8; 40]).unwrap();
    let obs = obs.to_str().unwrap().to_string();
    let bin = PathBuf::from(env!("CARGO_BIN_EXE_runtime"));
    let target = |sub: &str, base: Vec<String>| CliTarget {
        bin: bin.clone(),
        subcommand: s(&[sub]),
        base,
        // A path: every number is a valid file name, and each accepted case renders a GIF
        // of the whole episode (seconds); `run_cli.rs` tests the flag itself.
        skip: vec![("--gif".into(), "a path; each case renders a GIF".into())],
        env: vec![],
        cwd: Some(dir.to_path_buf()),
    };
    let targets = [
        target(
            "infer",
            [s(&["--model", &model, "--obs", &obs, "--count", "2"])].concat(),
        ),
        target(
            "bench",
            s(&[
                "--model",
                &model,
                "--runs",
                "2000",
                "--warmup",
                "10",
                "--seconds",
                "0.05",
            ]),
        ),
        target("profile", s(&["--model", &model, "--runs", "10"])),
        target("run", s(&["--model", &model, "--fast"])),
    ];
    let values = cli::values(seed, 3);
    let limits = CaseLimits {
        timeout: Duration::from_secs(60),
        ..CaseLimits::default()
    };
    let mut tally = Tally::default();
    for t in &targets {
        let flags = cli::value_flags(t).unwrap();
        assert!(
            flags.len() >= 3 && flags.iter().any(|f| f == "--model"),
            "{}: flags read from --help: {flags:?}",
            t.subcommand[0]
        );
        tally.add(cli::probe(t, &values, limits, 2).unwrap());
    }
    eprintln!("{}", tally.summary(seed, 8));
    assert!(
        tally.broken.is_empty(),
        "{}",
        cli::findings(&bin, &tally.broken)
    );
}
