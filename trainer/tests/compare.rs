//! `trainer compare` end to end: run directories as `trainer train` lays them out (config.toml
//! resolved by `trainer config`, eval.csv in the trainer's columns) grouped by task, critic and
//! observation kind, beside DrQ-v2's published curve from ../shared; table, PNG and CSV; and the
//! errors a user meets (not a run directory, a broken reference).

mod common;

use std::path::{Path, PathBuf};

use common::{run_ok, scratch, trainer};

const EVAL_HEADER: &str = "frame,step,episode,episode_return,episode_length,return_std,fps,\
critic_loss,actor_loss,mean_q,stddev,updates,wall_s";

/// A run directory with the resolved config of `critic`/`seed` and these (frame, return)
/// evaluations.
fn fake_run(root: &Path, critic: &str, seed: u32, evals: &[(u64, f64)]) -> PathBuf {
    let dir = root.join(format!("{critic}_s{seed}"));
    std::fs::create_dir_all(&dir).unwrap();
    let out = run_ok(trainer().args([
        "config",
        "--task",
        "cartpole_balance",
        "--critic",
        critic,
        "--seed",
        &seed.to_string(),
    ]));
    std::fs::write(dir.join("config.toml"), &out.stdout).unwrap();
    let mut csv = format!("{EVAL_HEADER}\n");
    for &(frame, ret) in evals {
        csv.push_str(&format!(
            "{frame},{},0,{ret},500.0,1.0,8.0,,,,1.0,0,1.0\n",
            frame / 2
        ));
    }
    std::fs::write(dir.join("eval.csv"), csv).unwrap();
    dir
}

fn reference_csv() -> PathBuf {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../shared/peers/drqv2/curves/dmc_cartpole_balance.csv");
    assert!(
        p.is_file(),
        "{} missing: the tests need ../shared beside the repository",
        p.display()
    );
    p
}

#[test]
fn groups_seeds_and_sets_them_beside_the_published_curve() {
    let root = scratch("compare");
    let a = fake_run(
        &root,
        "distributional",
        1,
        &[(0, 300.0), (20_000, 400.0), (40_000, 900.0)],
    );
    let b = fake_run(
        &root,
        "distributional",
        2,
        &[(0, 200.0), (20_000, 600.0), (40_000, 960.0)],
    );
    // A run killed mid-write: its last row is cut short and left out.
    let c = fake_run(&root, "scalar", 1, &[(0, 250.0), (20_000, 350.0)]);
    let mut text = std::fs::read_to_string(c.join("eval.csv")).unwrap();
    text.push_str("40000,20000,40,9");
    std::fs::write(c.join("eval.csv"), text).unwrap();

    let png = root.join("compare.png");
    let table = root.join("compare.csv");
    let out = run_ok(
        trainer()
            .arg("compare")
            .args([&a, &b, &c])
            .arg("--reference")
            .arg(reference_csv())
            .args(["--at", "20000,30000,40000"])
            .arg("--out")
            .arg(&png)
            .arg("--csv")
            .arg(&table),
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    let row = |name: &str| {
        stdout
            .lines()
            .find(|l| l.starts_with(&format!("| {name}")))
            .unwrap_or_else(|| panic!("no row {name} in:\n{stdout}"))
            .to_string()
    };
    assert!(
        stdout.starts_with("| curve | seeds | 20k | 30k | 40k |"),
        "{stdout}"
    );
    // Seeds 1 and 2: mean ± sample std; 30k lies between two evaluations.
    assert_eq!(
        row("D3rQ, pixels, cartpole_balance"),
        "| D3rQ, pixels, cartpole_balance | 2 | 500 ± 141 | 715 ± 92* | 930 ± 42 |"
    );
    assert_eq!(
        row("DrQ-v2 critic (scalar), pixels, cartpole_balance"),
        "| DrQ-v2 critic (scalar), pixels, cartpole_balance | 1 | 350 | — | — |"
    );
    // The published curve: its 10 seeds, evaluated every 20k frames.
    let published = row("DrQ-v2 (published), cartpole_balance");
    assert!(published.contains("| 10 |"), "{published}");
    assert_eq!(published.matches('±').count(), 3, "{published}");
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[1..4], b"PNG");
    let csv = std::fs::read_to_string(&table).unwrap();
    assert!(csv.starts_with("curve,seeds,frame,mean,std,n,interpolated\n"));
    assert!(csv.contains("\"D3rQ, pixels, cartpole_balance\",2,40000,930.0000,42.4264,2,false"));
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn names_what_is_wrong_with_its_inputs() {
    let root = scratch("compare-errors");
    let out = trainer().arg("compare").arg(&*root).output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("is not a run directory"), "{err}");

    let run = fake_run(&root, "distributional", 1, &[(0, 1.0), (10_000, 2.0)]);
    // The error `trainer compare` gives for a reference CSV of this text.
    let reference_error = |text: &str| {
        let bad = root.join("bad.csv");
        std::fs::write(&bad, text).unwrap();
        let out = trainer()
            .arg("compare")
            .arg(&run)
            .arg("--reference")
            .arg(&bad)
            .arg("--out")
            .arg(root.join("x.png"))
            .output()
            .unwrap();
        assert!(!out.status.success());
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    let err = reference_error("agent,task,seed,frame\nDrQ-v2,cartpole_balance,1,0\n");
    assert!(
        err.contains("bad.csv") && err.contains("episode_reward"),
        "{err}"
    );
    let err =
        reference_error("agent,task,seed,frame,episode_reward\nDrQ-v2,cartpole_balance,1,0,nan\n");
    assert!(
        err.contains("line 2") && err.contains("not a finite number"),
        "{err}"
    );
    std::fs::remove_dir_all(&root).unwrap();
}
