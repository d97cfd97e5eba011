//! The actor binary as an actor machine gets it: it links no libtorch (what `ldd` lists), and
//! every value of every flag it takes ends with a clear error or exit 0, never a panic, abort
//! or hang (`fuzzkit::cli`, flags read from its `--help`). Its work with a learner is tested
//! with the trainer's (`trainer/tests/broker.rs`, `reliability.rs`): the learner is libtorch.

use std::path::PathBuf;
use std::process::Command;
use std::time::Duration;

use fuzzkit::cli::{self, CaseLimits, CliTarget, Tally};

fn bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_actor"))
}

#[test]
fn the_actor_links_no_libtorch() {
    let out = Command::new("ldd")
        .arg(bin())
        .output()
        .expect("ldd runs (Debian's libc-bin)");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let libs = String::from_utf8_lossy(&out.stdout);
    for torch in ["libtorch", "libc10", "libcuda"] {
        assert!(!libs.contains(torch), "the actor links {torch}:\n{libs}");
    }
    // What it does link, so a change shows here: MuJoCo for the tasks, glibc.
    assert!(libs.contains("libmujoco"), "{libs}");
}

#[test]
fn no_value_of_any_flag_panics_aborts_or_hangs() {
    // Nothing listens there: each case that gets past its flags waits out --learner-timeout.
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .unwrap();
    let dir = std::env::temp_dir().join(format!("d3rq-actor-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let target = CliTarget {
        bin: bin(),
        subcommand: vec![],
        base: [
            "--broker",
            &format!("redis://127.0.0.1:{port}/0"),
            "--learner-timeout",
            "0.5",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect(),
        skip: vec![],
        env: vec![("RUST_BACKTRACE".into(), "0".into())],
        cwd: Some(dir.clone()),
    };
    let flags = cli::value_flags(&target).unwrap();
    assert!(
        [
            "--broker",
            "--run",
            "--learner-timeout",
            "--policy-every",
            "--gl"
        ]
        .iter()
        .all(|f| flags.iter().any(|g| g == f)),
        "flags read from --help: {flags:?}"
    );
    let seed = 20261222;
    let limits = CaseLimits {
        timeout: Duration::from_secs(60),
        ..CaseLimits::default()
    };
    let mut tally = Tally::default();
    tally.add(cli::probe(&target, &cli::values(seed, 2), limits, 2).unwrap());
    eprintln!("{}", tally.summary(seed, 4));
    assert!(
        tally.broken.is_empty(),
        "{}",
        cli::findings(&bin(), &tally.broken)
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
