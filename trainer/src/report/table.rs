//! The report as Markdown (stdout, READMEs) and as one long CSV (for plotting elsewhere).

use std::fmt::Write;

pub use crate::plot::frame_label;

use super::stats::{Estimate, Statistic};
use super::Report;

/// τ shown in the Markdown profile table (the CSV has every τ of the grid).
const TABLE_TAU_STEP: f64 = 100.0;

fn returns(e: &Estimate) -> String {
    format!("{:.0} [{:.0}, {:.0}]", e.value, e.low, e.high)
}

fn fraction(e: &Estimate) -> String {
    format!("{:.2} [{:.2}, {:.2}]", e.value, e.low, e.high)
}

/// Markdown: per group and frame the three statistics with 95 % intervals; the performance
/// profile and the probabilities of improvement at the last frame; the notes.
pub fn markdown(r: &Report, confidence: f64) -> String {
    let pct = confidence * 100.0;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "| group | frame | runs | mean [{pct:.0} % CI] | median [{pct:.0} % CI] | IQM [{pct:.0} % CI] |"
    );
    out.push_str("|---|---|---|---|---|---|\n");
    for (g, curve) in r.groups.iter().zip(&r.curves) {
        for p in curve {
            let mark = if p.interpolated { "*" } else { "" };
            let _ = writeln!(
                out,
                "| {} | {}{mark} | {} | {} | {} | {} |",
                g.name,
                frame_label(p.frame),
                p.runs,
                returns(&p.estimates[0]),
                returns(&p.estimates[1]),
                returns(&p.estimates[2])
            );
        }
    }
    let at = frame_label(r.last_frame);
    let mark = if r.last_interpolated { "*" } else { "" };
    let _ = write!(
        out,
        "\nPerformance profile at {at}{mark} frames: the fraction of runs with a return above τ\n\n| τ |"
    );
    for g in &r.groups {
        let _ = write!(out, " {} |", g.name);
    }
    out.push_str("\n|---|");
    out.push_str(&"---|".repeat(r.groups.len()));
    out.push('\n');
    for (i, &tau) in r.taus.iter().enumerate() {
        if (tau / TABLE_TAU_STEP).fract() != 0.0 {
            continue;
        }
        let _ = write!(out, "| {tau:.0} |");
        for profile in &r.profiles {
            let _ = write!(out, " {} |", fraction(&profile[i]));
        }
        out.push('\n');
    }
    if !r.improvements.is_empty() {
        let _ = writeln!(
            out,
            "\nProbability of improvement at {at}{mark} frames\n\n| X | Y | P(X > Y) [{pct:.0} % CI] | tasks |\n|---|---|---|---|"
        );
        for i in &r.improvements {
            let _ = writeln!(
                out,
                "| {} | {} | {} | {} |",
                r.groups[i.x].name,
                r.groups[i.y].name,
                fraction(&i.estimate),
                i.tasks.join(", ")
            );
        }
    }
    if r.curves.iter().flatten().any(|p| p.interpolated) || r.last_interpolated {
        out.push_str("\n\\* some run's return there lies between two of its evaluations (a straight line between them)\n");
    }
    for note in &r.notes {
        let _ = writeln!(out, "\nNote: {note}");
    }
    out
}

/// CSV, one estimate per row: `kind` is `curve` (statistic mean/median/IQM at `frame`),
/// `profile` (the fraction above `tau` at `frame`) or `improvement` (P(group > other)).
pub fn csv(r: &Report) -> String {
    let mut out = String::from(
        "kind,group,other,frame,tau,runs,interpolated,statistic,value,ci_low,ci_high\n",
    );
    let quote = |s: &str| format!("\"{}\"", s.replace('"', "\"\""));
    for (g, curve) in r.groups.iter().zip(&r.curves) {
        for p in curve {
            for (stat, e) in Statistic::ALL.iter().zip(&p.estimates) {
                let _ = writeln!(
                    out,
                    "curve,{},,{},,{},{},{},{},{},{}",
                    quote(&g.name),
                    p.frame,
                    p.runs,
                    p.interpolated,
                    stat.name(),
                    e.value,
                    e.low,
                    e.high
                );
            }
        }
    }
    for (g, profile) in r.groups.iter().zip(&r.profiles) {
        for (tau, e) in r.taus.iter().zip(profile) {
            let _ = writeln!(
                out,
                "profile,{},,{},{tau},,{},fraction_above,{},{},{}",
                quote(&g.name),
                r.last_frame,
                r.last_interpolated,
                e.value,
                e.low,
                e.high
            );
        }
    }
    for i in &r.improvements {
        let e = &i.estimate;
        let _ = writeln!(
            out,
            "improvement,{},{},{},,,{},probability_of_improvement,{},{},{}",
            quote(&r.groups[i.x].name),
            quote(&r.groups[i.y].name),
            r.last_frame,
            r.last_interpolated,
            e.value,
            e.low,
            e.high
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::super::{report, ReportGroup};
    use super::*;
    use crate::compare::SeedCurve;
    use crate::report::stats::Bootstrap;

    #[test]
    fn tables_hold_every_estimate() {
        let run = |seed: &str, v: f64| SeedCurve {
            group: String::new(),
            seed: seed.into(),
            points: vec![(0, 0.0), (10_000, v)],
            task: "t".into(),
        };
        let g = |name: &str, runs| ReportGroup {
            name: name.into(),
            reference: false,
            runs,
        };
        let b = Bootstrap {
            resamples: 2000,
            confidence: 0.95,
            seed: 1,
        };
        let r = report(
            vec![
                g("a", vec![run("1", 800.0), run("2", 900.0)]),
                g("b", vec![run("1", 100.0)]),
            ],
            vec![],
            &b,
        );
        let md = markdown(&r, 0.95);
        assert!(md.contains("| a | 10k | 2 | 850 ["), "{md}");
        assert!(
            md.contains("| 500 | 1.00 [1.00, 1.00] | 0.00 [0.00, 0.00] |"),
            "{md}"
        );
        assert!(md.contains("| a | b | 1.00 [1.00, 1.00] | t |"), "{md}");
        let csv = csv(&r);
        // 2 groups × 2 frames × 3 statistics, 2 × 101 τ, 2 ordered pairs, and the header.
        assert_eq!(csv.lines().count(), 1 + 12 + 202 + 2);
        assert!(
            csv.contains("curve,\"a\",,10000,,2,false,IQM,850,"),
            "{csv}"
        );
    }
}
