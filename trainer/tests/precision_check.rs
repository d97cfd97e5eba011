//! `trainer-lab precision-check` end to end on a tiny replay, CSV and PNG written: a variant compared
//! with itself is bit-identical update for update (so the comparison measures the precision and
//! nothing else), and bf16 against f32 is not (the variant really is applied).

mod common;

use std::path::PathBuf;

use common::{column, lab, read_csv};

/// Header and rows of the check's CSV.
type Table = (Vec<String>, Vec<Vec<String>>);

fn check(reference: &str, candidate: &str, name: &str) -> Table {
    let csv: PathBuf =
        std::env::temp_dir().join(format!("d3rq-precision-{}-{name}.csv", std::process::id()));
    let out = lab()
        .args(["precision-check", "--episodes", "1", "--updates", "4"])
        .args(["--every", "2", "--batch", "16", "--threads", "1"])
        .args(["--reference", reference, "--candidate", candidate])
        .arg("--csv")
        .arg(&csv)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "precision-check failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let table = read_csv(&csv);
    let png = std::fs::read(csv.with_extension("png")).expect("the plot beside the CSV");
    assert_eq!(&png[1..4], b"PNG");
    let _ = std::fs::remove_file(&csv);
    let _ = std::fs::remove_file(csv.with_extension("png"));
    assert_eq!(
        column(&table.0, &table.1, "update"),
        vec![2.0, 4.0],
        "one row per comparison"
    );
    table
}

#[test]
fn a_variant_against_itself_is_identical_and_other_batches_are_not() {
    let (h, rows) = check("f32-cl", "f32-cl", "same");
    for name in ["cand_weight_dist", "cand_action_diff", "cand_q_diff"] {
        assert_eq!(column(&h, &rows, name), vec![0.0, 0.0], "{name}");
    }
    for name in ["reseed_weight_dist", "reseed_action_diff", "reseed_q_diff"] {
        assert!(column(&h, &rows, name).iter().all(|&v| v > 0.0), "{name}");
    }
    assert_eq!(
        column(&h, &rows, "ref_critic_loss"),
        column(&h, &rows, "cand_critic_loss")
    );
}

#[test]
fn bf16_differs_from_f32_on_the_same_batches() {
    let (h, rows) = check("f32-cl", "bf16-cl", "bf16");
    for name in ["cand_weight_dist", "cand_action_diff", "cand_q_diff"] {
        let v = column(&h, &rows, name);
        assert!(v.iter().all(|&x| x.is_finite() && x > 0.0), "{name}: {v:?}");
    }
}
