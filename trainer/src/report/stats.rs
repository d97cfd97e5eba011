//! The aggregate statistics of rliable (Agarwal et al., "Deep RL at the Edge of the Statistical
//! Precipice", 2021), as its package defines them, on scores of one group: runs per task (the
//! strata). Mean: the mean over tasks of each task's mean over runs; median: the median of
//! those task means (with one task, the mean); IQM: the mean of the middle 50 % of all scores
//! (`scipy.stats.trim_mean(·, 0.25)`); the performance profile: the fraction of runs scoring
//! above τ, averaged over tasks; the probability of improvement P(X > Y): per task the
//! Mann–Whitney U statistic over all pairs (ties half) divided by the pairs, averaged over
//! tasks. Interval estimates: the stratified bootstrap (runs resampled with replacement within
//! each task; two groups resampled independently), percentile intervals with numpy's linear
//! interpolation.

use crate::rng::Rng;

/// One group's scores at one point: for each task, the score of each run.
#[derive(Debug, Clone, PartialEq)]
pub struct Scores {
    /// Per task, its runs' scores (each task at least one).
    pub tasks: Vec<Vec<f64>>,
}

impl Scores {
    /// All runs of all tasks.
    pub fn runs(&self) -> usize {
        self.tasks.iter().map(Vec::len).sum()
    }

    /// A stratified bootstrap resample: each task's runs drawn with replacement, as many as it
    /// has, into `out` (reused).
    fn resample_into(&self, rng: &mut Rng, out: &mut Scores) {
        out.tasks.resize(self.tasks.len(), Vec::new());
        for (task, resampled) in self.tasks.iter().zip(out.tasks.iter_mut()) {
            resampled.clear();
            let n = task.len() as u64;
            resampled.extend((0..n).map(|_| task[rng.below(n) as usize]));
        }
    }
}

/// An aggregate statistic of a group's scores.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Statistic {
    /// Mean over tasks of the task means.
    Mean,
    /// Median over tasks of the task means.
    Median,
    /// Interquartile mean of all scores.
    Iqm,
}

impl Statistic {
    /// The three, in the order tables show them.
    pub const ALL: [Statistic; 3] = [Statistic::Mean, Statistic::Median, Statistic::Iqm];

    /// Its name in tables and CSV.
    pub fn name(self) -> &'static str {
        match self {
            Statistic::Mean => "mean",
            Statistic::Median => "median",
            Statistic::Iqm => "IQM",
        }
    }

    /// Its value on `scores`.
    pub fn of(self, scores: &Scores) -> f64 {
        match self {
            Statistic::Mean => mean(&task_means(scores)),
            Statistic::Median => median(&task_means(scores)),
            Statistic::Iqm => {
                let mut all: Vec<f64> = scores.tasks.iter().flatten().copied().collect();
                trim_mean(&mut all, 0.25)
            }
        }
    }
}

/// A point estimate with its confidence interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// The statistic on the scores themselves.
    pub value: f64,
    /// Lower end of the interval.
    pub low: f64,
    /// Upper end of the interval.
    pub high: f64,
}

/// How intervals are estimated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bootstrap {
    /// Resamples per interval.
    pub resamples: usize,
    /// Interval size (0.95: the 2.5th to 97.5th percentile of the resampled statistic).
    pub confidence: f64,
    /// Seed of the resampling, so a report is the same every time it is made.
    pub seed: u64,
}

impl Bootstrap {
    /// `stat` of `scores` with a stratified-bootstrap percentile interval.
    pub fn estimate(&self, scores: &Scores, stat: impl Fn(&Scores) -> f64) -> Estimate {
        let mut rng = Rng::new(self.seed);
        let mut resampled = Scores { tasks: Vec::new() };
        let mut values: Vec<f64> = (0..self.resamples)
            .map(|_| {
                scores.resample_into(&mut rng, &mut resampled);
                stat(&resampled)
            })
            .collect();
        self.interval(stat(scores), &mut values)
    }

    /// `stat(x, y)` of two groups with an interval from resampling both, independently.
    pub fn estimate_pair(
        &self,
        x: &Scores,
        y: &Scores,
        stat: impl Fn(&Scores, &Scores) -> f64,
    ) -> Estimate {
        let mut rng = Rng::new(self.seed);
        let (mut rx, mut ry) = (Scores { tasks: Vec::new() }, Scores { tasks: Vec::new() });
        let mut values: Vec<f64> = (0..self.resamples)
            .map(|_| {
                x.resample_into(&mut rng, &mut rx);
                y.resample_into(&mut rng, &mut ry);
                stat(&rx, &ry)
            })
            .collect();
        self.interval(stat(x, y), &mut values)
    }

    fn interval(&self, value: f64, resampled: &mut [f64]) -> Estimate {
        resampled.sort_by(f64::total_cmp);
        let tail = 100.0 * (1.0 - self.confidence) / 2.0;
        Estimate {
            value,
            low: percentile(resampled, tail),
            high: percentile(resampled, 100.0 - tail),
        }
    }
}

/// Each task's mean over its runs.
fn task_means(scores: &Scores) -> Vec<f64> {
    scores.tasks.iter().map(|t| mean(t)).collect()
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

/// numpy's median: the middle value, or the mean of the two middle values.
fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    percentile(&s, 50.0)
}

/// `scipy.stats.trim_mean(v, cut)`: the mean after removing `floor(cut · n)` values from each
/// end of the sorted values.
pub fn trim_mean(v: &mut [f64], cut: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    let k = (cut * v.len() as f64) as usize;
    mean(&v[k..v.len() - k])
}

/// numpy's default (linear) percentile `q` (0 to 100) of `sorted`.
pub fn percentile(sorted: &[f64], q: f64) -> f64 {
    let Some(&last) = sorted.last() else {
        return f64::NAN;
    };
    let h = (sorted.len() - 1) as f64 * q / 100.0;
    let i = h.floor() as usize;
    match sorted.get(i + 1) {
        Some(&next) => sorted[i] + (h - i as f64) * (next - sorted[i]),
        None => last,
    }
}

/// The performance profile at τ: the fraction of runs scoring above `tau`, averaged over tasks.
pub fn fraction_above(scores: &Scores, tau: f64) -> f64 {
    let per_task: Vec<f64> = scores
        .tasks
        .iter()
        .map(|t| t.iter().filter(|&&s| s > tau).count() as f64 / t.len() as f64)
        .collect();
    mean(&per_task)
}

/// P(X > Y): per task, over all pairs of a run of X and a run of Y, 1 when X's is higher, ½
/// for a tie; averaged over tasks (`x` and `y` hold the same tasks in the same order).
pub fn probability_of_improvement(x: &Scores, y: &Scores) -> f64 {
    let per_task: Vec<f64> = x
        .tasks
        .iter()
        .zip(&y.tasks)
        .map(|(xs, ys)| {
            let wins: f64 = xs
                .iter()
                .flat_map(|a| ys.iter().map(move |b| (a, b)))
                .map(|(a, b)| match a.partial_cmp(b) {
                    Some(std::cmp::Ordering::Greater) => 1.0,
                    Some(std::cmp::Ordering::Equal) => 0.5,
                    _ => 0.0,
                })
                .sum();
            wins / (xs.len() * ys.len()) as f64
        })
        .collect();
    mean(&per_task)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn one_task(v: &[f64]) -> Scores {
        Scores {
            tasks: vec![v.to_vec()],
        }
    }

    #[test]
    fn statistics_match_their_definitions_by_hand() {
        // IQM: of 8 sorted scores the middle 4 (2 cut from each end); of 10, the middle 6.
        let eight = one_task(&[8.0, 1.0, 7.0, 2.0, 6.0, 3.0, 5.0, 4.0]);
        assert_eq!(Statistic::Iqm.of(&eight), 4.5);
        let ten = one_task(&[0.0, 0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 100.0, 100.0]);
        assert_eq!(Statistic::Iqm.of(&ten), 3.5);
        // Mean and median are over the task means: tasks [1, 3], [10], [0] → means 2, 10, 0.
        let three = Scores {
            tasks: vec![vec![1.0, 3.0], vec![10.0], vec![0.0]],
        };
        assert_eq!(Statistic::Mean.of(&three), 4.0);
        assert_eq!(Statistic::Median.of(&three), 2.0);
        // With one task the median is its mean, as in rliable.
        assert_eq!(Statistic::Median.of(&eight), 4.5);
        // The IQM pools all scores: [1, 3, 10, 0] → cut 1 each end → mean(1, 3).
        assert_eq!(Statistic::Iqm.of(&three), 2.0);
    }

    #[test]
    fn percentiles_interpolate_as_numpy_does() {
        let v = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(percentile(&v, 50.0), 2.5);
        assert!((percentile(&v, 2.5) - 1.075).abs() < 1e-12);
        assert_eq!(percentile(&v, 100.0), 4.0);
        assert_eq!(percentile(&v, 0.0), 1.0);
        assert_eq!(percentile(&[7.0], 97.5), 7.0);
    }

    #[test]
    fn profile_and_improvement_count_pairs_and_ties() {
        let s = one_task(&[100.0, 500.0, 900.0]);
        assert!((fraction_above(&s, 500.0) - 1.0 / 3.0).abs() < 1e-12);
        assert_eq!(fraction_above(&s, 99.0), 1.0);
        // x = [1, 2], y = [2, 3]: one tie of four pairs.
        let (x, y) = (one_task(&[1.0, 2.0]), one_task(&[2.0, 3.0]));
        assert_eq!(probability_of_improvement(&x, &y), 0.125);
        assert_eq!(probability_of_improvement(&y, &x), 0.875);
        assert_eq!(probability_of_improvement(&x, &x), 0.5);
    }

    #[test]
    fn bootstrap_intervals_are_the_resampling_distributions_percentiles() {
        let b = Bootstrap {
            resamples: 4000,
            confidence: 0.95,
            seed: 7,
        };
        // Two runs {0, 1}: the resampled mean is 0, ½ or 1 (¼, ½, ¼), so the 95 % interval
        // is [0, 1] exactly.
        let e = b.estimate(&one_task(&[0.0, 1.0]), |s| Statistic::Mean.of(s));
        assert_eq!((e.value, e.low, e.high), (0.5, 0.0, 1.0));
        // Equal runs: no spread.
        let e = b.estimate(&one_task(&[3.0; 5]), |s| Statistic::Iqm.of(s));
        assert_eq!((e.value, e.low, e.high), (3.0, 3.0, 3.0));
        // Strata are resampled apart: a task of one run never moves.
        let strata = Scores {
            tasks: vec![vec![10.0], vec![0.0, 1.0]],
        };
        let e = b.estimate(&strata, |s| s.tasks[0][0]);
        assert_eq!((e.low, e.high), (10.0, 10.0));
        // Seeded: the same interval every time.
        let runs = one_task(&[3.0, 9.0, 1.0, 4.0, 8.0]);
        let once = b.estimate(&runs, |s| Statistic::Iqm.of(s));
        assert_eq!(once, b.estimate(&runs, |s| Statistic::Iqm.of(s)));
        assert!(once.low <= once.value && once.value <= once.high);
        let p = b.estimate_pair(&one_task(&[5.0, 6.0]), &one_task(&[1.0, 2.0]), |x, y| {
            probability_of_improvement(x, y)
        });
        assert_eq!((p.value, p.low, p.high), (1.0, 1.0, 1.0));
    }
}
