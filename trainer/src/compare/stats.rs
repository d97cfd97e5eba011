//! Mean ± standard deviation over the seeds of a group, along the curve and at chosen frames.

use super::load::SeedCurve;

/// The seeds of one group (same task, critic and observation kind; or one published agent).
#[derive(Debug, Clone, PartialEq)]
pub struct Group {
    /// Legend name.
    pub name: String,
    /// Whether this is a published reference rather than our runs.
    pub reference: bool,
    /// Each seed's curve.
    pub seeds: Vec<SeedCurve>,
}

/// Mean and spread over seeds at one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Summary {
    /// Mean over the seeds that have a value there.
    pub mean: f64,
    /// Sample standard deviation (n − 1) over those seeds; 0 for one seed.
    pub std: f64,
    /// How many seeds had a value.
    pub n: usize,
    /// Whether some seed's value was interpolated between two evaluations.
    pub interpolated: bool,
}

/// Groups curves by their group name, keeping first-seen order.
pub fn group(curves: Vec<SeedCurve>, reference: bool) -> Vec<Group> {
    let mut groups: Vec<Group> = Vec::new();
    for curve in curves {
        match groups.iter_mut().find(|g| g.name == curve.group) {
            Some(g) => g.seeds.push(curve),
            None => groups.push(Group {
                name: curve.group.clone(),
                reference,
                seeds: vec![curve],
            }),
        }
    }
    groups
}

/// A seed's return at `frame`: its evaluation there, or the straight line between the two
/// evaluations around it (`true` then); `None` outside its evaluated range.
pub fn value_at(points: &[(u64, f64)], frame: u64) -> Option<(f64, bool)> {
    let i = points.partition_point(|p| p.0 < frame);
    let &(f1, v1) = points.get(i)?;
    if f1 == frame {
        return Some((v1, false));
    }
    let &(f0, v0) = points.get(i.checked_sub(1)?)?;
    let t = (frame - f0) as f64 / (f1 - f0) as f64;
    Some((v0 + t * (v1 - v0), true))
}

/// Mean ± std of `values` (sample std, n − 1).
fn summarise(values: &[f64], interpolated: bool) -> Option<Summary> {
    let n = values.len();
    if n == 0 {
        return None;
    }
    let mean = values.iter().sum::<f64>() / n as f64;
    let std = if n > 1 {
        (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt()
    } else {
        0.0
    };
    Some(Summary {
        mean,
        std,
        n,
        interpolated,
    })
}

impl Group {
    /// The group at `frame`, over the seeds evaluated around it.
    pub fn at(&self, frame: u64) -> Option<Summary> {
        let mut values = Vec::with_capacity(self.seeds.len());
        let mut interpolated = false;
        for seed in &self.seeds {
            if let Some((v, interp)) = value_at(&seed.points, frame) {
                values.push(v);
                interpolated |= interp;
            }
        }
        summarise(&values, interpolated)
    }

    /// The curve to draw: at every frame some seed was evaluated (up to `max_frame`), mean ±
    /// std over the seeds evaluated exactly there.
    pub fn curve(&self, max_frame: u64) -> Vec<(u64, Summary)> {
        let mut frames: Vec<u64> = self
            .seeds
            .iter()
            .flat_map(|s| s.points.iter().map(|p| p.0))
            .filter(|&f| f <= max_frame)
            .collect();
        frames.sort_unstable();
        frames.dedup();
        frames
            .into_iter()
            .filter_map(|f| {
                let values: Vec<f64> = self
                    .seeds
                    .iter()
                    .filter_map(|s| s.points.iter().find(|p| p.0 == f).map(|p| p.1))
                    .collect();
                Some((f, summarise(&values, false)?))
            })
            .collect()
    }

    /// The last frame any seed was evaluated at.
    pub fn last_frame(&self) -> u64 {
        self.seeds
            .iter()
            .filter_map(|s| s.points.last().map(|p| p.0))
            .max()
            .unwrap_or(0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn seed(group: &str, seed: &str, points: &[(u64, f64)]) -> SeedCurve {
        SeedCurve {
            group: group.into(),
            seed: seed.into(),
            points: points.to_vec(),
            task: "cartpole_balance".into(),
        }
    }

    #[test]
    fn value_at_an_evaluation_between_two_and_outside() {
        let p = [(0, 10.0), (10_000, 110.0), (20_000, 310.0)];
        assert_eq!(value_at(&p, 10_000), Some((110.0, false)));
        assert_eq!(value_at(&p, 15_000), Some((210.0, true)));
        assert_eq!(value_at(&p, 0), Some((10.0, false)));
        assert_eq!(value_at(&p, 20_001), None);
        assert_eq!(value_at(&[], 0), None);
        assert_eq!(value_at(&[(5, 1.0)], 4), None);
    }

    #[test]
    fn groups_by_name_and_summarises_over_seeds() {
        let groups = group(
            vec![
                seed("a", "1", &[(0, 0.0), (10, 100.0)]),
                seed("b", "1", &[(0, 5.0)]),
                seed("a", "2", &[(0, 2.0), (10, 300.0), (20, 400.0)]),
            ],
            false,
        );
        assert_eq!(groups.len(), 2);
        assert_eq!(groups[0].name, "a");
        assert_eq!(groups[0].seeds.len(), 2);
        let s = groups[0].at(10).unwrap();
        assert_eq!((s.mean, s.n, s.interpolated), (200.0, 2, false));
        // sample std of {100, 300}: sqrt(2 · 100² / 1)
        assert!((s.std - 141.421356).abs() < 1e-5);
        // Only seed 2 reaches frame 20; seed 1 does not count there.
        let s = groups[0].at(20).unwrap();
        assert_eq!((s.mean, s.std, s.n), (400.0, 0.0, 1));
        let s = groups[0].at(5).unwrap();
        assert_eq!((s.mean, s.interpolated), ((50.0 + 151.0) / 2.0, true));
        assert_eq!(groups[0].at(30), None);
        assert_eq!(groups[0].last_frame(), 20);
        let curve = groups[0].curve(10);
        assert_eq!(curve.iter().map(|c| c.0).collect::<Vec<_>>(), vec![0, 10]);
        assert_eq!(curve[0].1.mean, 1.0);
    }
}
