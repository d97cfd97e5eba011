//! The comparison as a Markdown table (what the README shows) and as CSV (for plotting
//! elsewhere): one row per group, one column per chosen frame.

use super::{Group, Summary};

pub use crate::plot::frame_label;

fn cell(summary: Option<Summary>) -> String {
    match summary {
        None => "—".into(),
        Some(s) => {
            let mark = if s.interpolated { "*" } else { "" };
            if s.n > 1 {
                format!("{:.0} ± {:.0}{mark}", s.mean, s.std)
            } else {
                format!("{:.0}{mark}", s.mean)
            }
        }
    }
}

/// Markdown: group, seeds, then mean ± std at each of `frames`; a note below when a value was
/// interpolated between evaluations.
pub fn markdown(groups: &[Group], frames: &[u64]) -> String {
    let mut out = String::from("| curve | seeds |");
    for &f in frames {
        out.push_str(&format!(" {} |", frame_label(f)));
    }
    out.push_str("\n|---|---|");
    out.push_str(&"---|".repeat(frames.len()));
    out.push('\n');
    let mut any_interpolated = false;
    for g in groups {
        out.push_str(&format!("| {} | {} |", g.name, g.seeds.len()));
        for &f in frames {
            let s = g.at(f);
            any_interpolated |= s.is_some_and(|s| s.interpolated);
            out.push_str(&format!(" {} |", cell(s)));
        }
        out.push('\n');
    }
    out.push_str(
        "\nmean ± sample std over seeds (one seed: its value); — : not evaluated that far",
    );
    if any_interpolated {
        out.push_str("; * : between two evaluations, linearly interpolated");
    }
    out.push('\n');
    out
}

/// CSV: `curve,seeds,frame,mean,std,n,interpolated`, one line per group and frame that has a
/// value.
pub fn csv(groups: &[Group], frames: &[u64]) -> String {
    let mut out = String::from("curve,seeds,frame,mean,std,n,interpolated\n");
    for g in groups {
        for &f in frames {
            if let Some(s) = g.at(f) {
                out.push_str(&format!(
                    "\"{}\",{},{f},{:.4},{:.4},{},{}\n",
                    g.name.replace('"', "\"\""),
                    g.seeds.len(),
                    s.mean,
                    s.std,
                    s.n,
                    s.interpolated
                ));
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::compare::{group, SeedCurve};

    #[test]
    fn labels_frames_compactly() {
        assert_eq!(frame_label(20_000), "20k");
        assert_eq!(frame_label(1_500), "1.5k");
        assert_eq!(frame_label(800), "800");
        assert_eq!(frame_label(0), "0");
    }

    #[test]
    fn table_rows_cells_and_notes() {
        let seed = |g: &str, s: &str, p: &[(u64, f64)]| SeedCurve {
            group: g.into(),
            seed: s.into(),
            points: p.to_vec(),
            task: "t".into(),
        };
        let mut groups = group(vec![seed("ours", "1", &[(0, 1.0), (20_000, 900.4)])], false);
        groups.extend(group(
            vec![
                seed("paper", "1", &[(0, 0.0), (20_000, 100.0)]),
                seed("paper", "2", &[(0, 0.0), (20_000, 300.0)]),
            ],
            true,
        ));
        let md = markdown(&groups, &[10_000, 20_000, 40_000]);
        let lines: Vec<&str> = md.lines().collect();
        assert_eq!(lines[0], "| curve | seeds | 10k | 20k | 40k |");
        assert_eq!(lines[2], "| ours | 1 | 451* | 900 | — |");
        assert_eq!(lines[3], "| paper | 2 | 100 ± 71* | 200 ± 141 | — |");
        assert!(md.contains("interpolated"));
        let csv = csv(&groups, &[20_000, 40_000]);
        assert_eq!(csv.lines().count(), 3);
        assert_eq!(
            csv.lines().nth(2).unwrap(),
            "\"paper\",2,20000,200.0000,141.4214,2,false"
        );
    }
}
