//! `dmc rollout --actions FILE --steps N` with fewer lines than N steps says so instead of
//! silently stopping early.

use std::process::Command;

#[test]
fn more_steps_than_action_lines_is_refused_naming_both() {
    let dir = std::env::temp_dir().join(format!("dmc-rollout-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("two.txt");
    std::fs::write(&file, "[0.1]\n[-0.2]\n").unwrap();
    let run = |steps: &str| {
        Command::new(env!("CARGO_BIN_EXE_dmc"))
            .args(["rollout", "--task", "cartpole_swingup", "--actions"])
            .arg(&file)
            .args(["--steps", steps])
            .output()
            .expect("dmc runs")
    };
    let out = run("5");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("--steps 5") && err.contains("2 action line(s)"),
        "{err}"
    );
    // As many steps as lines (or fewer) still runs: the reset line and one per step.
    let out = run("2");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(String::from_utf8_lossy(&out.stdout).lines().count(), 3);
    let _ = std::fs::remove_dir_all(dir);
}
