//! Latency statistics: per-stage samples, percentiles, and a table or JSON report.
//!
//! A [`LatencyRecorder`] keeps every sample (nanoseconds) in a buffer reserved up front, so
//! recording inside a control loop does not allocate while the reserve lasts. Percentiles are
//! exact (nearest rank over the sorted samples), computed once at the end.

use serde::Serialize;
use std::fmt::Write as _;
use std::time::Duration;

/// Samples of one quantity (a stage's latency, the wake-up jitter, …).
#[derive(Debug, Clone)]
pub struct LatencyRecorder {
    name: String,
    nanos: Vec<u64>,
}

impl LatencyRecorder {
    /// A recorder for `name` with room for `capacity` samples before it allocates.
    pub fn with_capacity(name: impl Into<String>, capacity: usize) -> Self {
        LatencyRecorder {
            name: name.into(),
            nanos: Vec::with_capacity(capacity),
        }
    }

    /// The quantity's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Records one sample.
    pub fn record(&mut self, d: Duration) {
        self.nanos
            .push(u64::try_from(d.as_nanos()).unwrap_or(u64::MAX));
    }

    /// Number of samples recorded.
    pub fn len(&self) -> usize {
        self.nanos.len()
    }

    /// Whether no sample was recorded.
    pub fn is_empty(&self) -> bool {
        self.nanos.is_empty()
    }

    /// Forgets the samples and keeps the reserve (e.g. after a warm-up).
    pub fn clear(&mut self) {
        self.nanos.clear();
    }

    /// Percentiles of the samples so far.
    pub fn summary(&self) -> Summary {
        Summary::of_nanos(&self.nanos)
    }
}

/// Percentiles of a set of durations, in milliseconds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Summary {
    /// Number of samples.
    pub runs: usize,
    /// Mean.
    pub mean_ms: f64,
    /// Median.
    pub p50_ms: f64,
    /// 90th percentile.
    pub p90_ms: f64,
    /// 99th percentile.
    pub p99_ms: f64,
    /// 99.9th percentile.
    pub p999_ms: f64,
    /// Largest sample.
    pub max_ms: f64,
}

impl Summary {
    /// Summary of samples given in nanoseconds (any order). All zeros when empty.
    pub fn of_nanos(samples: &[u64]) -> Summary {
        if samples.is_empty() {
            return Summary {
                runs: 0,
                mean_ms: 0.0,
                p50_ms: 0.0,
                p90_ms: 0.0,
                p99_ms: 0.0,
                p999_ms: 0.0,
                max_ms: 0.0,
            };
        }
        let mut sorted = samples.to_vec();
        sorted.sort_unstable();
        let ms = |ns: u64| ns as f64 / 1e6;
        let mean = sorted.iter().map(|&x| x as f64).sum::<f64>() / sorted.len() as f64 / 1e6;
        Summary {
            runs: sorted.len(),
            mean_ms: mean,
            p50_ms: ms(percentile(&sorted, 0.50)),
            p90_ms: ms(percentile(&sorted, 0.90)),
            p99_ms: ms(percentile(&sorted, 0.99)),
            p999_ms: ms(percentile(&sorted, 0.999)),
            max_ms: ms(*sorted.last().unwrap_or(&0)),
        }
    }

    /// Summary of durations.
    pub fn of_durations(samples: &[Duration]) -> Summary {
        let nanos: Vec<u64> = samples
            .iter()
            .map(|d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
            .collect();
        Summary::of_nanos(&nanos)
    }
}

/// Nearest-rank percentile of sorted samples: the smallest sample with at least `q` of the
/// samples at or below it. `q` in `[0, 1]`; `sorted` must be non-empty.
pub fn percentile(sorted: &[u64], q: f64) -> u64 {
    let n = sorted.len();
    let rank = (q * n as f64).ceil() as usize;
    sorted[rank.clamp(1, n) - 1]
}

/// One named row of a report.
#[derive(Debug, Clone, Serialize)]
pub struct Row {
    /// What was measured.
    pub name: String,
    /// Its percentiles.
    #[serde(flatten)]
    pub summary: Summary,
}

/// The end-of-run report of a control loop: per-stage latencies, wake-up jitter, deadline
/// misses.
#[derive(Debug, Clone, Serialize)]
pub struct LoopReport {
    /// One row per stage (render, stack/convert, infer, actuate/step, whole tick, …).
    pub stages: Vec<Row>,
    /// Wake-up jitter: how late each on-time tick was released after its deadline.
    pub jitter: Summary,
    /// Ticks released in total.
    pub ticks: u64,
    /// Ticks whose deadline had passed when the previous tick's work ended.
    pub deadline_misses: u64,
    /// Grid deadlines skipped (no tick) because of those overruns.
    pub skipped_deadlines: u64,
    /// Period of the schedule in milliseconds (0 when running as fast as possible).
    pub period_ms: f64,
}

impl LoopReport {
    /// Builds a report from stage recorders and the jitter recorder.
    pub fn new(
        stages: &[&LatencyRecorder],
        jitter: &LatencyRecorder,
        ticks: u64,
        deadline_misses: u64,
        skipped_deadlines: u64,
        period: Duration,
    ) -> Self {
        LoopReport {
            stages: stages
                .iter()
                .map(|r| Row {
                    name: r.name().to_string(),
                    summary: r.summary(),
                })
                .collect(),
            jitter: jitter.summary(),
            ticks,
            deadline_misses,
            skipped_deadlines,
            period_ms: period.as_secs_f64() * 1e3,
        }
    }

    /// The report as a fixed-width text table.
    pub fn to_table(&self) -> String {
        let mut rows = self.stages.clone();
        rows.push(Row {
            name: "wake-up jitter".into(),
            summary: self.jitter,
        });
        let mut out = render_table(&rows);
        let _ = writeln!(
            out,
            "ticks {}  deadline misses {}  skipped deadlines {}  period {:.3} ms",
            self.ticks, self.deadline_misses, self.skipped_deadlines, self.period_ms
        );
        out
    }
}

/// Renders rows as a table: name, runs, p50, p90, p99, p99.9, max (milliseconds).
pub fn render_table(rows: &[Row]) -> String {
    let width = rows.iter().map(|r| r.name.len()).max().unwrap_or(0).max(5);
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{:<width$} {:>8} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "stage", "runs", "p50 ms", "p90 ms", "p99 ms", "p99.9 ms", "max ms"
    );
    for r in rows {
        let s = &r.summary;
        let _ = writeln!(
            out,
            "{:<width$} {:>8} {:>9.4} {:>9.4} {:>9.4} {:>9.4} {:>9.4}",
            r.name, s.runs, s.p50_ms, s.p90_ms, s.p99_ms, s.p999_ms, s.max_ms
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_rank_percentiles() {
        let v: Vec<u64> = (1..=1000).collect();
        assert_eq!(percentile(&v, 0.5), 500);
        assert_eq!(percentile(&v, 0.9), 900);
        assert_eq!(percentile(&v, 0.99), 990);
        assert_eq!(percentile(&v, 0.999), 999);
        assert_eq!(percentile(&v, 1.0), 1000);
        assert_eq!(percentile(&v, 0.0), 1);
        assert_eq!(percentile(&[7], 0.999), 7);
    }

    #[test]
    fn summary_is_order_independent_and_in_ms() {
        let mut v: Vec<u64> = (1..=2000).map(|i| i * 1000).collect(); // 1 µs .. 2 ms
        v.reverse();
        let s = Summary::of_nanos(&v);
        assert_eq!(s.runs, 2000);
        assert_eq!(s.p50_ms, 1.0);
        assert_eq!(s.p99_ms, 1.98);
        assert_eq!(s.p999_ms, 1.998);
        assert_eq!(s.max_ms, 2.0);
        assert!((s.mean_ms - 1.0005).abs() < 1e-12);
    }

    #[test]
    fn empty_summary_is_zero() {
        let s = Summary::of_nanos(&[]);
        assert_eq!(s.runs, 0);
        assert_eq!(s.max_ms, 0.0);
    }

    #[test]
    fn recorder_does_not_grow_within_its_reserve() {
        let mut r = LatencyRecorder::with_capacity("infer", 100);
        let cap = r.nanos.capacity();
        for i in 0..100 {
            r.record(Duration::from_micros(i));
        }
        assert_eq!(r.nanos.capacity(), cap);
        assert_eq!(r.len(), 100);
        r.clear();
        assert!(r.is_empty());
        assert_eq!(r.nanos.capacity(), cap);
    }

    #[test]
    fn report_renders_every_stage_and_serialises() {
        let mut infer = LatencyRecorder::with_capacity("infer", 4);
        let mut jitter = LatencyRecorder::with_capacity("jitter", 4);
        for us in [100, 200, 300, 400] {
            infer.record(Duration::from_micros(us));
            jitter.record(Duration::from_micros(us / 10));
        }
        let report = LoopReport::new(&[&infer], &jitter, 4, 1, 2, Duration::from_millis(20));
        let table = report.to_table();
        assert!(
            table.contains("infer") && table.contains("wake-up jitter"),
            "{table}"
        );
        assert!(table.contains("deadline misses 1"), "{table}");
        let json: serde_json::Value = serde_json::to_value(&report).unwrap();
        assert_eq!(json["stages"][0]["name"], "infer");
        assert_eq!(json["stages"][0]["p50_ms"], 0.2);
        assert_eq!(json["deadline_misses"], 1);
        assert_eq!(json["period_ms"], 20.0);
    }
}
