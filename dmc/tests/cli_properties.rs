//! Every flag of every `dmc` subcommand that takes a value, given NaN, ±inf, 0, −1, 1e300,
//! u64::MAX, i64::MIN and seeded huge or tiny numbers, exits 0 or with a clear error: never a
//! panic, an abort or a hang (`fuzzkit::cli`; flags read from each subcommand's `--help`).
//! `D3RQ_CLI_SEED` picks other random values.

use fuzzkit::cli::{self, CaseLimits, CliTarget, Tally};
use std::path::PathBuf;

fn s(v: &[&str]) -> Vec<String> {
    v.iter().map(|x| x.to_string()).collect()
}

#[test]
fn no_value_of_any_flag_panics_aborts_or_hangs() {
    let seed: u64 = std::env::var("D3RQ_CLI_SEED")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(20261220);
    let dir = std::env::temp_dir().join(format!("dmc-cli-properties-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bin = PathBuf::from(env!("CARGO_BIN_EXE_dmc"));
    let target = |sub: &str, base: Vec<String>| CliTarget {
        bin: bin.clone(),
        subcommand: s(&[sub]),
        base,
        skip: vec![],
        env: vec![],
        cwd: Some(dir.clone()),
    };
    let targets = [
        target(
            "rollout",
            s(&["--task", "cartpole_swingup", "--random", "--steps", "5"]),
        ),
        target(
            "render",
            s(&[
                "--task",
                "cartpole_swingup",
                "--out",
                "frame.png",
                "--steps",
                "2",
                "--size",
                "64",
            ]),
        ),
        target(
            "bench",
            s(&[
                "--tasks",
                "cartpole_swingup",
                "--only",
                "physics",
                "--seconds",
                "0.01",
                "--chunks",
                "1",
            ]),
        ),
    ];
    let values = cli::values(seed, 3);
    let mut tally = Tally::default();
    for t in &targets {
        tally.add(cli::probe(t, &values, CaseLimits::default(), 2).unwrap());
    }
    eprintln!("{}", tally.summary(seed, 0));
    let _ = std::fs::remove_dir_all(&dir);
    assert!(
        tally.broken.is_empty(),
        "{}",
        cli::findings(&bin, &tally.broken)
    );
}
