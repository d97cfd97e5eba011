//! A time-boxed, reproducible fuzzing campaign over one target.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::PathBuf;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use crate::alloc::CappedAlloc;
use crate::mutate::Mutator;

/// What the target made of one input.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Outcome {
    /// Loaded (and, where the target goes on, ran) without error.
    Accepted,
    /// Refused with this error message.
    Refused(String),
}

impl Outcome {
    /// `Accepted` for `Ok`, `Refused` with the error's `Display` (its whole chain for anyhow
    /// errors, with `{:#}`) for `Err`.
    pub fn of<T, E: std::fmt::Display>(r: Result<T, E>) -> Outcome {
        match r {
            Ok(_) => Outcome::Accepted,
            Err(e) => Outcome::Refused(format!("{e:#}")),
        }
    }
}

/// A structure-aware mutation: a target-specific change of a valid input (`None`: none
/// applies to this one, use a byte-level mutation).
pub type Structured<'a> = dyn Fn(&mut Mutator, &[u8]) -> Option<Vec<u8>> + 'a;

/// Inputs that broke the target's contract: a panic, an empty error message, a valid corpus
/// input refused.
#[derive(Debug, Default)]
pub struct Findings(pub Vec<String>);

/// What a campaign did.
#[derive(Debug)]
pub struct Report {
    /// The target's name.
    pub name: String,
    /// Corpus inputs (all run unmutated first).
    pub corpus: usize,
    /// Inputs run, corpus included.
    pub cases: u64,
    /// Inputs the target accepted.
    pub accepted: u64,
    /// Inputs refused, by message (digits replaced by `#`, cut at 90 characters).
    pub refused: BTreeMap<String, u64>,
    /// What broke.
    pub findings: Findings,
    /// Peak live heap bytes during the mutants (when the campaign knows the allocator).
    pub peak_heap: Option<usize>,
    /// Wall time.
    pub elapsed: Duration,
    /// The seed (`D3RQ_FUZZ_SEED`).
    pub seed: u64,
}

impl Report {
    /// One Markdown table row: target, corpus, cases, accepted, refused (distinct messages),
    /// findings, peak heap MB, seconds.
    pub fn table_row(&self) -> String {
        let refused: u64 = self.refused.values().sum();
        let peak = self
            .peak_heap
            .map_or("–".to_string(), |b| format!("{:.0}", b as f64 / 1e6));
        format!(
            "| {} | {} | {} | {} | {} ({} kinds) | {} | {} | {:.0} |",
            self.name,
            self.corpus,
            self.cases,
            self.accepted,
            refused,
            self.refused.len(),
            self.findings.0.len(),
            peak,
            self.elapsed.as_secs_f64()
        )
    }

    /// The row and the commonest refusals, for a person reading the test's output.
    pub fn summary(&self) -> String {
        let mut s = format!("{}\n", self.table_row());
        let mut kinds: Vec<(&String, &u64)> = self.refused.iter().collect();
        kinds.sort_by(|a, b| b.1.cmp(a.1));
        for (msg, n) in kinds.iter().take(8) {
            let _ = writeln!(s, "    {n:>7} × {msg}");
        }
        for f in &self.findings.0 {
            let _ = writeln!(s, "  FINDING: {f}");
        }
        s
    }

    /// Panics listing every finding (the test fails), after printing the summary.
    pub fn assert_clean(&self) {
        eprintln!("{}", self.summary());
        assert!(
            self.findings.0.is_empty(),
            "fuzz {}: {} finding(s):\n{}",
            self.name,
            self.findings.0.len(),
            self.findings.0.join("\n")
        );
    }
}

/// One target's campaign: the corpus unmutated, then seeded mutants until the budget is
/// spent. Settings come from the environment so the same test runs 30 s in CI and hours by
/// hand:
///
/// * `D3RQ_FUZZ_SECONDS`: time budget (default: the test's, ≈ 30 s);
/// * `D3RQ_FUZZ_SEED`: campaign seed (default 1; each case's mutation follows from seed and
///   case index);
/// * `D3RQ_FUZZ_CASE`: run only this case (to reproduce a finding).
pub struct Campaign {
    name: String,
    budget: Duration,
    seed: u64,
    only_case: Option<u64>,
    hang_after: Duration,
    out_dir: PathBuf,
    alloc: Option<&'static CappedAlloc>,
}

impl Campaign {
    /// A campaign named `name` (used in messages and the findings folder) with a default
    /// budget of `default_seconds`.
    pub fn new(name: &str, default_seconds: u64) -> Self {
        let env_u64 = |k: &str| {
            std::env::var(k)
                .ok()
                .and_then(|v| v.trim().parse::<u64>().ok())
        };
        Campaign {
            name: name.to_string(),
            budget: Duration::from_secs(env_u64("D3RQ_FUZZ_SECONDS").unwrap_or(default_seconds)),
            seed: env_u64("D3RQ_FUZZ_SEED").unwrap_or(1),
            only_case: env_u64("D3RQ_FUZZ_CASE"),
            hang_after: Duration::from_secs(60),
            out_dir: std::env::temp_dir().join("d3rq-fuzz").join(name),
            alloc: None,
        }
    }

    /// How long one case may run before it counts as a hang (default 60 s: debug builds on
    /// a loaded 2-core machine are slow; a real hang never ends).
    pub fn hang_after(mut self, d: Duration) -> Self {
        self.hang_after = d;
        self
    }

    /// Where findings are saved (default: `$TMPDIR/d3rq-fuzz/NAME`).
    pub fn out_dir(mut self, dir: impl Into<PathBuf>) -> Self {
        self.out_dir = dir.into();
        self
    }

    /// The test binary's global allocator, for the peak-heap figure.
    pub fn allocator(mut self, alloc: &'static CappedAlloc) -> Self {
        self.alloc = Some(alloc);
        self
    }

    /// Runs `target` on every corpus input, then on mutants (half structure-aware when
    /// `structured` is given) until the budget is spent.
    pub fn run(
        &self,
        corpus: &[Vec<u8>],
        structured: Option<&Structured<'_>>,
        mut target: impl FnMut(&[u8]) -> Outcome,
    ) -> Report {
        assert!(!corpus.is_empty(), "fuzz {}: empty corpus", self.name);
        let started = Instant::now();
        let mut report = Report {
            name: self.name.clone(),
            corpus: corpus.len(),
            cases: 0,
            accepted: 0,
            refused: BTreeMap::new(),
            findings: Findings::default(),
            peak_heap: None,
            elapsed: Duration::ZERO,
            seed: self.seed,
        };
        let watchdog = Watchdog::start(&self.name, self.hang_after, self.out_dir.clone());

        for (i, input) in corpus.iter().enumerate() {
            match self.run_case(&mut target, input, &watchdog, &format!("corpus input {i}")) {
                Ok(Outcome::Accepted) => report.accepted += 1,
                Ok(Outcome::Refused(msg)) => report
                    .findings
                    .0
                    .push(format!("corpus input {i} (valid) was refused: {msg}")),
                Err(f) => report.findings.0.push(f),
            }
            report.cases += 1;
        }

        if let Some(a) = self.alloc {
            a.reset_peak();
        }
        let cases: Box<dyn Iterator<Item = u64>> = match self.only_case {
            Some(c) => Box::new(std::iter::once(c)),
            None => Box::new(0..),
        };
        for case in cases {
            if self.only_case.is_none() && started.elapsed() >= self.budget {
                break;
            }
            let mut m = Mutator::new(case_seed(self.seed, case));
            let base = m.pick(corpus).clone();
            let mutant = match structured {
                Some(s) if m.chance(0.5) => {
                    let mut x = s(&mut m, &base).unwrap_or_else(|| m.mutate_bytes(&base, corpus));
                    if m.chance(0.2) {
                        x = m.mutate_bytes(&x, corpus);
                    }
                    x
                }
                _ => m.mutate_bytes(&base, corpus),
            };
            let label = format!(
                "case {case} (D3RQ_FUZZ_SEED={} D3RQ_FUZZ_CASE={case})",
                self.seed
            );
            match self.run_case(&mut target, &mutant, &watchdog, &label) {
                Ok(Outcome::Accepted) => report.accepted += 1,
                Ok(Outcome::Refused(msg)) if msg.trim().is_empty() => {
                    let path = self.save(&format!("case-{case}"), &mutant);
                    report
                        .findings
                        .0
                        .push(format!("{label}: refused with an empty message ({path})"));
                }
                Ok(Outcome::Refused(msg)) => {
                    *report.refused.entry(refusal_kind(&msg)).or_default() += 1;
                }
                Err(f) => {
                    let path = self.save(&format!("case-{case}"), &mutant);
                    report.findings.0.push(format!("{f} ({path})"));
                }
            }
            report.cases += 1;
        }
        watchdog.stop();
        report.peak_heap = self.alloc.map(|a| a.peak());
        report.elapsed = started.elapsed();
        report
    }

    fn run_case(
        &self,
        target: &mut impl FnMut(&[u8]) -> Outcome,
        input: &[u8],
        watchdog: &Watchdog,
        label: &str,
    ) -> Result<Outcome, String> {
        watchdog.begin(label, input);
        let result = catch_unwind(AssertUnwindSafe(|| target(input)));
        watchdog.end();
        result.map_err(|payload| {
            let msg = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "(non-string panic)".to_string());
            format!("{label}: panicked: {msg}")
        })
    }

    fn save(&self, stem: &str, bytes: &[u8]) -> String {
        save_input(&self.out_dir, stem, bytes)
    }
}

fn save_input(dir: &std::path::Path, stem: &str, bytes: &[u8]) -> String {
    let path = dir.join(format!("{stem}.bin"));
    match std::fs::create_dir_all(dir).and_then(|_| std::fs::write(&path, bytes)) {
        Ok(()) => format!("input saved to {}", path.display()),
        Err(e) => format!("input not saved: {e}"),
    }
}

/// Each case's own seed, so case N can be made again without the N − 1 before it.
fn case_seed(seed: u64, case: u64) -> u64 {
    // SplitMix64 finaliser over seed and case.
    let mut z = seed
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add(case)
        .wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A refusal's message with numbers blanked and whitespace folded, so the same error on different values counts
/// once.
fn refusal_kind(msg: &str) -> String {
    let mut out = String::new();
    let mut last_digit = false;
    for c in msg.chars().take(90) {
        if c.is_whitespace() {
            if !out.ends_with(' ') {
                out.push(' ');
            }
            last_digit = false;
        } else if c.is_ascii_digit() {
            if !last_digit {
                out.push('#');
            }
            last_digit = true;
        } else {
            out.push(c);
            last_digit = false;
        }
    }
    out
}

/// The case in progress, for the watchdog.
struct Current {
    label: String,
    input: Vec<u8>,
    since: Option<Instant>,
    stop: bool,
}

/// A thread that aborts the test, saving the input, when one case runs past `hang_after`:
/// a hang must fail the suite, not stall it.
struct Watchdog {
    current: Arc<Mutex<Current>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Watchdog {
    fn start(name: &str, hang_after: Duration, out_dir: PathBuf) -> Watchdog {
        let current = Arc::new(Mutex::new(Current {
            label: String::new(),
            input: Vec::new(),
            since: None,
            stop: false,
        }));
        let shared = current.clone();
        let name = name.to_string();
        let thread = std::thread::spawn(move || loop {
            std::thread::sleep(Duration::from_millis(100));
            let c = shared.lock().unwrap_or_else(|p| p.into_inner());
            if c.stop {
                return;
            }
            if let Some(since) = c.since {
                if since.elapsed() > hang_after {
                    let saved = save_input(&out_dir, "hang", &c.input);
                    eprintln!(
                        "fuzz {name}: {} has run for {:.0} s: a hang ({saved}); aborting",
                        c.label,
                        since.elapsed().as_secs_f64()
                    );
                    std::process::abort();
                }
            }
        });
        Watchdog {
            current,
            thread: Some(thread),
        }
    }

    fn begin(&self, label: &str, input: &[u8]) {
        let mut c = self.current.lock().unwrap_or_else(|p| p.into_inner());
        c.label.clear();
        c.label.push_str(label);
        c.input.clear();
        c.input.extend_from_slice(input);
        c.since = Some(Instant::now());
    }

    fn end(&self) {
        self.current.lock().unwrap_or_else(|p| p.into_inner()).since = None;
    }

    fn stop(mut self) {
        self.current.lock().unwrap_or_else(|p| p.into_inner()).stop = true;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse_len_prefixed(b: &[u8]) -> Outcome {
        let Some((&n, rest)) = b.split_first() else {
            return Outcome::Refused("empty".into());
        };
        if rest.len() < n as usize {
            return Outcome::Refused(format!("needs {n} bytes, has {}", rest.len()));
        }
        Outcome::Accepted
    }

    #[test]
    fn a_robust_target_is_clean_and_its_refusals_are_grouped() {
        let corpus = vec![vec![3, 1, 2, 3], vec![0]];
        let report = Campaign::new("selftest-clean", 1).run(&corpus, None, parse_len_prefixed);
        assert!(report.findings.0.is_empty(), "{:?}", report.findings);
        assert!(report.cases > 100, "{} cases in 1 s", report.cases);
        assert!(report
            .refused
            .keys()
            .any(|k| k.starts_with("needs # bytes")));
        assert!(report.table_row().starts_with("| selftest-clean | 2 |"));
    }

    #[test]
    fn a_panicking_target_is_found_and_its_input_saved() {
        let dir = std::env::temp_dir().join(format!("fuzzkit-selftest-{}", std::process::id()));
        let corpus = vec![vec![3, 1, 2, 3]];
        let report = Campaign::new("selftest-panic", 1)
            .out_dir(&dir)
            .run(&corpus, None, |b| {
                // Trusts the length byte: indexing past the end panics.
                let n = b.first().copied().unwrap_or(0) as usize;
                let _ = b[n];
                Outcome::Accepted
            });
        assert!(
            !report.findings.0.is_empty(),
            "the out-of-bounds read is found"
        );
        assert!(
            report.findings.0[0].contains("panicked"),
            "{:?}",
            report.findings
        );
        assert!(std::fs::read_dir(&dir).unwrap().count() > 0, "inputs saved");
        let _ = std::fs::remove_dir_all(dir);
    }

    #[test]
    fn a_refused_corpus_input_is_a_finding() {
        let report = Campaign::new("selftest-corpus", 0).run(&[vec![9]], None, parse_len_prefixed);
        assert_eq!(report.findings.0.len(), 1);
        assert!(report.findings.0[0].contains("corpus input 0"));
    }

    #[test]
    fn case_seeds_differ_and_repeat() {
        assert_eq!(case_seed(1, 5), case_seed(1, 5));
        assert_ne!(case_seed(1, 5), case_seed(1, 6));
        assert_ne!(case_seed(1, 5), case_seed(2, 5));
    }
}
