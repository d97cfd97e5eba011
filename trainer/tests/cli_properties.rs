//! Every flag of every `trainer` and `trainer-lab` subcommand that takes a value, and every number of the
//! configuration (`--set KEY=VALUE`, keys read from `trainer config`), given NaN, ±inf, 0, −1,
//! 1e300, u64::MAX, i64::MIN and seeded huge or tiny numbers, exits 0 or with a clear error:
//! never a panic, an abort or a hang (`fuzzkit::cli`; flags read from each subcommand's
//! `--help`, so a new flag or key is probed without touching this test). `D3RQ_CLI_SEED`
//! picks other random values.

mod common;

use common::redis_server::RedisServer;
use fuzzkit::cli::{self, CaseEnd, CaseLimits, CliTarget, Tally};
use std::path::{Path, PathBuf};
use std::time::Duration;

fn s(v: &[&str]) -> Vec<String> {
    v.iter().map(|x| x.to_string()).collect()
}

/// The numeric keys of the resolved configuration (`key = 12`, `key = 0.5`) as `section.key`,
/// from `trainer config`'s TOML.
fn numeric_config_keys(bin: &Path) -> Vec<String> {
    let out = std::process::Command::new(bin)
        .arg("config")
        .env("OMP_WAIT_POLICY", "passive")
        .output()
        .expect("trainer config runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut section = String::new();
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| {
            if let Some(s) = l.trim().strip_prefix('[').and_then(|r| r.strip_suffix(']')) {
                section = s.to_string();
                return None;
            }
            let (k, v) = l.split_once(" = ")?;
            v.trim()
                .parse::<f64>()
                .is_ok()
                .then(|| format!("{section}.{}", k.trim()))
        })
        .collect()
}

#[test]
fn no_value_of_any_flag_or_setting_panics_aborts_or_hangs() {
    let seed: u64 = std::env::var("D3RQ_CLI_SEED")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(20261220);
    let dir = common::scratch("cli-properties");
    let bin = PathBuf::from(env!("CARGO_BIN_EXE_trainer"));
    let lab = PathBuf::from(env!("CARGO_BIN_EXE_trainer-lab"));
    let redis = RedisServer::start("cli-properties", None);
    // A finished run for export and compare to read.
    let runs = dir.join("fixture");
    common::run_ok(
        common::trainer()
            .args(common::tiny_state_run(&runs, 1000))
            .env("OMP_WAIT_POLICY", "passive"),
    );
    let run = common::only_run(&runs, "cartpole_balance").expect("the fixture run");
    let run = run.display().to_string();
    let case_runs = dir.join("runs");
    let target_of = |bin: &Path, sub: &str, base: Vec<String>, skip: &[(&str, &str)]| CliTarget {
        bin: bin.to_path_buf(),
        subcommand: s(&[sub]),
        base,
        skip: skip
            .iter()
            .map(|(f, why)| (f.to_string(), why.to_string()))
            .collect(),
        // Passive OpenMP from the start: the trainer would otherwise re-execute itself once.
        env: vec![
            ("OMP_WAIT_POLICY".into(), "passive".into()),
            ("RUST_BACKTRACE".into(), "0".into()),
        ],
        cwd: Some(dir.to_path_buf()),
    };
    let target =
        |sub: &str, base: Vec<String>, skip: &[(&str, &str)]| target_of(&bin, sub, base, skip);
    let lab_target =
        |sub: &str, base: Vec<String>, skip: &[(&str, &str)]| target_of(&lab, sub, base, skip);
    let path_flag = ("--runs-dir", "a path: every number is a valid folder name");
    // A path where every number is a valid file name: each case would run the whole command.
    let out_file = |flag: &'static str| (flag, "an output path: every number is a valid file name");
    let targets = [
        target(
            "train",
            // Without its first word, the subcommand the target names.
            common::tiny_state_run(&case_runs, 1000)[1..].to_vec(),
            &[path_flag],
        ),
        target("config", vec![], &[]),
        target(
            "export",
            s(&[
                "--run",
                &run,
                "--out",
                "x.onnx",
                "--check-observations",
                "2",
            ]),
            &[],
        ),
        target("compare", s(&[&run, "--out", "c.png"]), &[]),
        lab_target(
            "bench-update",
            s(&[
                "--obs",
                "state",
                "--batch",
                "16",
                "--rounds",
                "1",
                "--per-round",
                "1",
                "--warmup",
                "0",
                "--variants",
                "f32",
                "--threads",
                "1",
            ]),
            &[("--pytorch", "a path to a Python; bench-update runs it")],
        ),
        lab_target(
            "bench-acting",
            s(&["--obs", "state", "--rounds", "1", "--steps", "1"]),
            &[],
        ),
        lab_target(
            "bench-broker",
            s(&[
                "--broker",
                &redis.url(),
                "--obs",
                "state",
                "--episodes",
                "1",
                "--repeat",
                "1",
            ]),
            &[],
        ),
        lab_target(
            "profile-update",
            s(&[
                "--batch",
                "8",
                "--updates",
                "1",
                "--warmup",
                "0",
                "--threads",
                "1",
            ]),
            &[out_file("--csv")],
        ),
        lab_target(
            "precision-check",
            s(&[
                "--episodes",
                "1",
                "--updates",
                "2",
                "--every",
                "1",
                "--batch",
                "8",
                "--threads",
                "1",
            ]),
            &[out_file("--csv")],
        ),
        lab_target(
            "parity-bundle",
            s(&[
                "--episodes",
                "1",
                "--updates",
                "1",
                "--batch",
                "4",
                "--threads",
                "1",
            ]),
            &[out_file("--out")],
        ),
    ];
    let values = cli::values(seed, 1);
    let limits = CaseLimits {
        timeout: Duration::from_secs(90),
        ..CaseLimits::default()
    };
    let mut tally = Tally::default();
    for t in &targets {
        let started = std::time::Instant::now();
        let cases = cli::probe(t, &values, limits, 2).unwrap();
        eprintln!(
            "{}: {} cases in {:.0} s",
            t.subcommand[0],
            cases.len(),
            started.elapsed().as_secs_f64()
        );
        tally.add(cases);
    }
    // Every number of the configuration through `config`, which resolves and validates it;
    // what `config` accepts then goes through a short `train`, which uses it (what it refuses
    // `train` refuses by the same check before anything starts).
    let keys = numeric_config_keys(&bin);
    assert!(
        keys.iter().any(|k| k == "agent.batch_size") && keys.len() >= 10,
        "numeric keys read from `trainer config`: {keys:?}"
    );
    let config = &targets[1];
    let config_cases = cli::run_cases(
        config,
        &cli::set_cases(&[], "--set", &keys, &values),
        limits,
        2,
    );
    let accepted: Vec<Vec<String>> = config_cases
        .iter()
        .filter(|c| matches!(c.end, CaseEnd::Ok))
        .map(|c| [targets[0].base.clone(), c.args[1..].to_vec()].concat())
        .collect();
    tally.add(config_cases);
    let started = std::time::Instant::now();
    let train_cases = cli::run_cases(&targets[0], &accepted, limits, 2);
    eprintln!(
        "train with each setting `config` accepted: {} cases in {:.0} s",
        train_cases.len(),
        started.elapsed().as_secs_f64()
    );
    tally.add(train_cases);
    eprintln!("{} ({} config keys)", tally.summary(seed, 8), keys.len());
    assert!(
        tally.broken.is_empty(),
        "{}",
        cli::findings(&bin, &tally.broken)
    );
}
