//! `trainer report`: many runs as researchers report them (rliable's conventions, [`stats`]).
//! Runs are grouped by critic and by every resolved-config value that differs between them (or
//! by the keys named), tasks are the strata; per evaluation frame each group's mean, median
//! and IQM with stratified-bootstrap confidence intervals, and at the last frame all groups
//! reached, the performance profile and the probability of improvement of each group over each
//! other. Published curves (DrQ-v2's ten seeds) join as reference groups. [`table`] writes
//! the Markdown and CSV.

use std::collections::{BTreeMap, BTreeSet};

use toml::Value;

use crate::compare::{value_at, CompareError, SeedCurve};
use crate::config::{Config, CriticKind};

pub mod stats;
pub mod table;

use stats::{Bootstrap, Estimate, Scores, Statistic};

/// Config keys that never form groups: what differs between seeds of one experiment, how long
/// a run was asked to go (runs of one group may stop at different frames), and where and how
/// it writes.
const NOT_GROUPING: [&str; 13] = [
    "seed",
    "task",
    "train_frames",
    "checkpoint_every_frames",
    "save_replay",
    "save_gif",
    "runs_dir",
    "file",
    "sets",
    "flags",
    "threads",
    "prefetch_batches",
    "worker_timeout_seconds",
];

/// Why a report cannot be made.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// A run or reference could not be read.
    #[error(transparent)]
    Compare(#[from] CompareError),
    /// `--group-by` names a key the configuration does not have.
    #[error("--group-by {key}: no such configuration key; the keys are {known}")]
    UnknownKey {
        /// The key given.
        key: String,
        /// The keys there are.
        known: String,
    },
}

/// A run's curve with its resolved configuration.
pub struct Run {
    /// Its configuration (`config.toml`).
    pub config: Config,
    /// Its evaluations.
    pub curve: SeedCurve,
}

/// Runs (or published seeds) reported together.
#[derive(Debug, Clone, PartialEq)]
pub struct ReportGroup {
    /// Legend name: the agent, then each grouping key that sets it apart.
    pub name: String,
    /// A published reference, not our runs.
    pub reference: bool,
    /// Each run's curve (its task is its stratum).
    pub runs: Vec<SeedCurve>,
}

impl ReportGroup {
    /// The last frame every run of the group reached.
    pub fn reached(&self) -> u64 {
        self.runs
            .iter()
            .map(|r| r.points.last().map_or(0, |p| p.0))
            .min()
            .unwrap_or(0)
    }

    /// Every frame some run was evaluated at, up to `last`.
    fn frames(&self, last: u64) -> Vec<u64> {
        let frames: BTreeSet<u64> = self
            .runs
            .iter()
            .flat_map(|r| r.points.iter().map(|p| p.0))
            .filter(|&f| f <= last)
            .collect();
        frames.into_iter().collect()
    }

    /// The runs' scores at `frame`, by task (interpolated between evaluations where a run was
    /// not evaluated there: `true` then); runs that do not span `frame` are left out.
    pub fn scores_at(&self, frame: u64) -> (Scores, bool) {
        self.scores_in(frame, |_| true)
    }

    /// [`ReportGroup::scores_at`] of the runs of the tasks `keep` takes.
    fn scores_in(&self, frame: u64, keep: impl Fn(&str) -> bool) -> (Scores, bool) {
        let mut by_task: BTreeMap<&str, Vec<f64>> = BTreeMap::new();
        let mut interpolated = false;
        for run in self.runs.iter().filter(|r| keep(&r.task)) {
            if let Some((v, interp)) = value_at(&run.points, frame) {
                by_task.entry(&run.task).or_default().push(v);
                interpolated |= interp;
            }
        }
        let tasks = by_task.into_values().collect();
        (Scores { tasks }, interpolated)
    }

    /// The tasks of its runs.
    pub fn tasks(&self) -> BTreeSet<&str> {
        self.runs.iter().map(|r| r.task.as_str()).collect()
    }
}

/// The agent's name in legends.
fn agent(critic: CriticKind) -> &'static str {
    match critic {
        CriticKind::Distributional => "D3rQ",
        CriticKind::Scalar => "DrQ-v2 critic",
    }
}

/// A config as key → value text (its TOML values).
fn flat(config: &Config) -> BTreeMap<String, String> {
    match Value::try_from(config) {
        Ok(Value::Table(t)) => t.into_iter().map(|(k, v)| (k, v.to_string())).collect(),
        _ => BTreeMap::new(),
    }
}

/// Groups `runs`: by critic and by every key whose value differs between runs (leaving out
/// [`NOT_GROUPING`]), or, with `by`, by exactly those keys.
pub fn group_runs(runs: Vec<Run>, by: &[String]) -> Result<Vec<ReportGroup>, ReportError> {
    let flats: Vec<BTreeMap<String, String>> = runs.iter().map(|r| flat(&r.config)).collect();
    let keys: Vec<String> = if by.is_empty() {
        let mut differing: Vec<String> = Vec::new();
        if let Some(first) = flats.first() {
            for key in first.keys() {
                let values: BTreeSet<Option<&String>> = flats.iter().map(|f| f.get(key)).collect();
                if values.len() > 1 && key != "critic" && !NOT_GROUPING.contains(&key.as_str()) {
                    differing.push(key.clone());
                }
            }
        }
        differing
    } else {
        let known: BTreeSet<&String> = flats.iter().flat_map(|f| f.keys()).collect();
        for key in by {
            if !known.contains(key) {
                let known: Vec<&str> = known.iter().map(|k| k.as_str()).collect();
                return Err(ReportError::UnknownKey {
                    key: key.clone(),
                    known: known.join(", "),
                });
            }
        }
        by.iter().filter(|k| *k != "critic").cloned().collect()
    };
    let by_critic = by.is_empty() || by.iter().any(|k| k == "critic");
    let mut groups: Vec<ReportGroup> = Vec::new();
    for (run, f) in runs.into_iter().zip(&flats) {
        let mut parts: Vec<String> = Vec::new();
        if by_critic {
            parts.push(agent(run.config.critic).to_string());
        }
        for key in &keys {
            let value = f.get(key).map_or("—", String::as_str);
            parts.push(format!("{key}={}", value.trim_matches('"')));
        }
        let name = if parts.is_empty() {
            "all runs".to_string()
        } else {
            parts.join(", ")
        };
        match groups.iter_mut().find(|g| g.name == name) {
            Some(g) => g.runs.push(run.curve),
            None => groups.push(ReportGroup {
                name,
                reference: false,
                runs: vec![run.curve],
            }),
        }
    }
    Ok(groups)
}

/// Published seeds as reference groups, one per agent (its tasks the strata).
pub fn reference_groups(curves: Vec<SeedCurve>) -> Vec<ReportGroup> {
    let mut groups: Vec<ReportGroup> = Vec::new();
    for curve in curves {
        // `load_reference` names a curve "AGENT (published), TASK": the group is the agent's.
        let suffix = format!(", {}", curve.task);
        let name = curve
            .group
            .strip_suffix(&suffix)
            .unwrap_or(&curve.group)
            .to_string();
        match groups.iter_mut().find(|g| g.name == name) {
            Some(g) => g.runs.push(curve),
            None => groups.push(ReportGroup {
                name,
                reference: true,
                runs: vec![curve],
            }),
        }
    }
    groups
}

/// One group at one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct CurvePoint {
    /// The frame.
    pub frame: u64,
    /// Runs with a score there.
    pub runs: usize,
    /// Some run's score there lies between two of its evaluations.
    pub interpolated: bool,
    /// Mean, median and IQM ([`Statistic::ALL`]'s order) with intervals.
    pub estimates: [Estimate; 3],
}

/// P(X > Y) at the report's last frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Improvement {
    /// Index of X in the report's groups.
    pub x: usize,
    /// Index of Y.
    pub y: usize,
    /// The probability with its interval.
    pub estimate: Estimate,
    /// The tasks both groups have (the strata averaged over).
    pub tasks: Vec<String>,
}

/// Everything `trainer report` prints, writes and draws.
#[derive(Debug, Clone, PartialEq)]
pub struct Report {
    /// Our groups, then the references.
    pub groups: Vec<ReportGroup>,
    /// Per group, its curve up to the frame all its runs reached (references: up to the last
    /// frame any of ours reached).
    pub curves: Vec<Vec<CurvePoint>>,
    /// The frame the profiles and improvements are taken at: the last frame all our runs
    /// reached.
    pub last_frame: u64,
    /// Whether some score at `last_frame` was interpolated.
    pub last_interpolated: bool,
    /// τ of the performance profile.
    pub taus: Vec<f64>,
    /// Per group, the fraction of runs above each τ at `last_frame`.
    pub profiles: Vec<Vec<Estimate>>,
    /// Each ordered pair of groups with a task in common.
    pub improvements: Vec<Improvement>,
    /// What a reader must know: runs of different lengths, pairs without a common task.
    pub notes: Vec<String>,
}

/// Step of the performance profile's τ grid (returns of DMC tasks lie in [0, 1000]).
pub const TAU_STEP: f64 = 10.0;

/// Computes the report of `ours` beside `references` (see the module docs).
pub fn report(ours: Vec<ReportGroup>, references: Vec<ReportGroup>, b: &Bootstrap) -> Report {
    let mut notes = Vec::new();
    let last_frame = ours.iter().map(ReportGroup::reached).min().unwrap_or(0);
    let longest = ours.iter().map(ReportGroup::reached).max().unwrap_or(0);
    for g in &ours {
        let ends: BTreeSet<u64> = g
            .runs
            .iter()
            .map(|r| r.points.last().map_or(0, |p| p.0))
            .collect();
        if ends.len() > 1 {
            notes.push(format!(
                "{}: its runs end at {} frames; its curve stops at {}, the frames all of them reached",
                g.name,
                ends.iter()
                    .map(|&f| table::frame_label(f))
                    .collect::<Vec<_>>()
                    .join(", "),
                table::frame_label(g.reached())
            ));
        }
    }
    if ours.iter().any(|g| g.reached() != last_frame) {
        notes.push(format!(
            "the profiles and improvements are at {} frames, the last frame every group reached",
            table::frame_label(last_frame)
        ));
    }
    let groups: Vec<ReportGroup> = ours.into_iter().chain(references).collect();
    let curves = groups
        .iter()
        .map(|g| {
            let last = if g.reference { longest } else { g.reached() };
            g.frames(last)
                .into_iter()
                .map(|frame| {
                    let (scores, interpolated) = g.scores_at(frame);
                    let estimates = Statistic::ALL.map(|st| b.estimate(&scores, |s| st.of(s)));
                    CurvePoint {
                        frame,
                        runs: scores.runs(),
                        interpolated,
                        estimates,
                    }
                })
                .collect()
        })
        .collect();
    let at_last: Vec<(Scores, bool)> = groups.iter().map(|g| g.scores_at(last_frame)).collect();
    let last_interpolated = at_last.iter().any(|(_, i)| *i);
    let top = at_last
        .iter()
        .flat_map(|(s, _)| s.tasks.iter().flatten())
        .fold(1000.0f64, |m, &v| m.max(v));
    let steps = (top / TAU_STEP).ceil() as usize;
    let taus: Vec<f64> = (0..=steps).map(|i| i as f64 * TAU_STEP).collect();
    let profiles = at_last
        .iter()
        .map(|(scores, _)| {
            taus.iter()
                .map(|&tau| b.estimate(scores, |s| stats::fraction_above(s, tau)))
                .collect()
        })
        .collect();
    let mut improvements = Vec::new();
    for x in 0..groups.len() {
        for y in x + 1..groups.len() {
            let common: Vec<String> = groups[x]
                .tasks()
                .intersection(&groups[y].tasks())
                .map(|t| t.to_string())
                .collect();
            if common.is_empty() {
                notes.push(format!(
                    "{} and {} share no task: no probability of improvement",
                    groups[x].name, groups[y].name
                ));
                continue;
            }
            let shared = |task: &str| common.iter().any(|t| t == task);
            let (sx, _) = groups[x].scores_in(last_frame, shared);
            let (sy, _) = groups[y].scores_in(last_frame, shared);
            if sx.tasks.len() != common.len() || sy.tasks.len() != common.len() {
                continue; // a run set without scores at the last frame
            }
            let e = b.estimate_pair(&sx, &sy, stats::probability_of_improvement);
            // P(Y > X) = 1 − P(X > Y) on every resample (ties count ½ both ways).
            let reverse = Estimate {
                value: 1.0 - e.value,
                low: 1.0 - e.high,
                high: 1.0 - e.low,
            };
            improvements.push(Improvement {
                x,
                y,
                estimate: e,
                tasks: common.clone(),
            });
            improvements.push(Improvement {
                x: y,
                y: x,
                estimate: reverse,
                tasks: common,
            });
        }
    }
    Report {
        groups,
        curves,
        last_frame,
        last_interpolated,
        taus,
        profiles,
        improvements,
        notes,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn curve(task: &str, seed: &str, points: &[(u64, f64)]) -> SeedCurve {
        SeedCurve {
            group: String::new(),
            seed: seed.into(),
            points: points.to_vec(),
            task: task.into(),
        }
    }

    fn group(name: &str, runs: Vec<SeedCurve>) -> ReportGroup {
        ReportGroup {
            name: name.into(),
            reference: false,
            runs,
        }
    }

    const B: Bootstrap = Bootstrap {
        resamples: 2000,
        confidence: 0.95,
        seed: 1,
    };

    #[test]
    fn runs_are_grouped_by_critic_and_the_keys_that_differ() {
        let config = |critic: &str, seed: u32, batch: u32, frames: u32| Run {
            config: Config::resolve(&crate::config::UserLayers {
                sets: vec![
                    format!("critic=\"{critic}\""),
                    format!("seed={seed}"),
                    format!("batch_size={batch}"),
                    format!("train_frames={frames}"),
                ],
                ..Default::default()
            })
            .unwrap(),
            curve: curve("cartpole_balance", &seed.to_string(), &[(0, 1.0)]),
        };
        let runs = || {
            vec![
                config("distributional", 1, 256, 100_000),
                config("distributional", 2, 256, 200_000),
                config("scalar", 1, 256, 100_000),
                config("distributional", 3, 128, 100_000),
            ]
        };
        let g = group_runs(runs(), &[]).unwrap();
        let names: Vec<&str> = g.iter().map(|g| g.name.as_str()).collect();
        // Seeds and lengths never split a group; the batch size does.
        assert_eq!(
            names,
            [
                "D3rQ, batch_size=256",
                "DrQ-v2 critic, batch_size=256",
                "D3rQ, batch_size=128"
            ]
        );
        assert_eq!(g[0].runs.len(), 2);
        let g = group_runs(runs(), &["critic".into()]).unwrap();
        assert_eq!(g.len(), 2);
        assert_eq!(g[0].runs.len(), 3);
        let e = group_runs(runs(), &["batch".into()])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("--group-by batch") && e.contains("batch_size"),
            "{e}"
        );
    }

    #[test]
    fn curves_stop_where_all_runs_reached_and_pairs_compare_at_the_last_common_frame() {
        let a = group(
            "a",
            vec![
                curve("t", "1", &[(0, 100.0), (10, 500.0), (20, 900.0)]),
                curve("t", "2", &[(0, 100.0), (10, 300.0)]),
            ],
        );
        let b = group(
            "b",
            vec![
                curve("t", "1", &[(0, 0.0), (10, 100.0), (20, 200.0)]),
                curve("t", "2", &[(0, 0.0), (5, 50.0), (20, 200.0)]),
            ],
        );
        let r = report(vec![a, b], vec![], &B);
        assert_eq!(r.last_frame, 10);
        assert_eq!(
            r.curves[0].iter().map(|p| p.frame).collect::<Vec<_>>(),
            [0, 10]
        );
        // b's seed 2 is interpolated at 10 (50 → 200 over 5..20: 100).
        assert_eq!(
            r.curves[1].iter().map(|p| p.frame).collect::<Vec<_>>(),
            [0, 5, 10, 20]
        );
        let at10 = &r.curves[1][2];
        assert!(at10.interpolated);
        assert_eq!(at10.estimates[0].value, 100.0);
        assert!(r
            .notes
            .iter()
            .any(|n| n.contains("a: its runs end at 10, 20")));
        // At frame 10: a = {500, 300}, b = {100, 100}: every pair a win.
        let ab = r
            .improvements
            .iter()
            .find(|i| (i.x, i.y) == (0, 1))
            .unwrap();
        assert_eq!(ab.estimate.value, 1.0);
        let ba = r
            .improvements
            .iter()
            .find(|i| (i.x, i.y) == (1, 0))
            .unwrap();
        assert_eq!(ba.estimate.value, 0.0);
        // Profile at τ = 200: a has both runs above, b none.
        let i200 = r.taus.iter().position(|&t| t == 200.0).unwrap();
        assert_eq!(r.profiles[0][i200].value, 1.0);
        assert_eq!(r.profiles[1][i200].value, 0.0);
        assert_eq!(*r.taus.last().unwrap(), 1000.0);
    }

    #[test]
    fn references_are_grouped_by_agent_and_cut_at_our_longest_run() {
        let published = |seed: &str| SeedCurve {
            group: "drqv2 (published), t".into(),
            ..curve("t", seed, &[(0, 10.0), (20, 30.0), (40, 50.0)])
        };
        let refs = reference_groups(vec![published("1"), published("2")]);
        assert_eq!(refs.len(), 1);
        assert_eq!(refs[0].name, "drqv2 (published)");
        let ours = group("ours", vec![curve("t", "1", &[(0, 0.0), (20, 40.0)])]);
        let r = report(vec![ours], refs, &B);
        assert_eq!(
            r.curves[1].iter().map(|p| p.frame).collect::<Vec<_>>(),
            [0, 20]
        );
        let other = group("elsewhere", vec![curve("u", "1", &[(0, 0.0), (20, 1.0)])]);
        let r = report(vec![r.groups[0].clone(), other], vec![], &B);
        assert!(r.improvements.is_empty());
        assert!(r.notes.iter().any(|n| n.contains("share no task")));
    }
}
