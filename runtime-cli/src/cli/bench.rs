//! `runtime bench`: single-observation latency percentiles and throughput.
//!
//! Latency: one thread, one observation per call, `--runs` timed calls after `--warmup`
//! untimed ones, observations cycling through a fixed pseudo-random set (so the input is
//! not always the same bytes in cache), on `--intra-threads` threads per observation (1: the
//! calling thread alone; more: `Policy::set_intra_threads`). Throughput: `--threads` threads,
//! each with its own `Policy` on the shared model, acting as fast as they can for `--seconds`.

use super::ModelArgs;
use anyhow::bail;
use runtime::flags::Seconds;
use runtime::stats::{render_table, Row, Summary};
use runtime::{ElemType, Policy};
use serde::Serialize;
use std::time::Instant;

/// Arguments of `runtime bench`.
#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    model: ModelArgs,
    /// Threads for the throughput measurement (independent policies on the shared model).
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// Threads computing each observation of the latency measurement together (the
    /// latency mode of `Policy::set_intra_threads`; 1 = one thread).
    #[arg(long, default_value_t = 1)]
    intra_threads: usize,
    /// Timed single-observation runs (at least 2000).
    #[arg(long, default_value_t = 5000)]
    runs: usize,
    /// Untimed runs before.
    #[arg(long, default_value_t = 300)]
    warmup: usize,
    /// Duration of the throughput measurement, seconds (above 0, at most a week).
    #[arg(long, default_value = "2", value_parser = Seconds::parse_positive)]
    seconds: Seconds,
    /// Observations per call, for a graph with a symbolic batch dimension (latency is per
    /// call; throughput counts observations).
    #[arg(long, default_value_t = 1)]
    batch: usize,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    json: bool,
}

#[derive(Serialize)]
struct Report {
    model: String,
    engine: String,
    /// The native engine's kernel path (`avx512`, `avx2`, `portable`); null on tract.
    kernels: Option<&'static str>,
    /// How the dense layers' weights are stored (`f32`, `bf16`).
    dense_weights: &'static str,
    runs: usize,
    p50_ms: f64,
    p90_ms: f64,
    p99_ms: f64,
    p999_ms: f64,
    max_ms: f64,
    mean_ms: f64,
    /// Threads per observation of the latency rows.
    intra_threads: usize,
    /// Observations per call.
    batch: usize,
    threads: usize,
    throughput_obs_per_s: f64,
    throughput_1_thread_obs_per_s: f64,
}

/// The most timed (or warm-up) runs of one benchmark.
const MAX_RUNS: usize = 1_000_000;
/// The most throughput threads.
const MAX_THREADS: usize = 1024;

/// A few deterministic pseudo-random observations of the policy's input type.
pub enum ObsSet {
    /// Bytes.
    U8(Vec<Vec<u8>>),
    /// Floats in [-1, 1).
    F32(Vec<Vec<f32>>),
}

impl ObsSet {
    /// `count` observations for `policy`.
    pub fn new(policy: &Policy, count: usize) -> ObsSet {
        let n = policy.info().obs_len();
        let mut s = 0x2545_F491_4F6C_DD1Du64;
        let mut next = move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            s
        };
        match policy.info().input_type {
            ElemType::U8 => ObsSet::U8(
                (0..count)
                    .map(|_| (0..n).map(|_| (next() >> 56) as u8).collect())
                    .collect(),
            ),
            ElemType::F32 => ObsSet::F32(
                (0..count)
                    .map(|_| {
                        (0..n)
                            .map(|_| (next() >> 40) as f32 / (1u64 << 23) as f32 - 1.0)
                            .collect()
                    })
                    .collect(),
            ),
        }
    }

    /// Acts on observation `i` (modulo the set size).
    pub fn act(&self, policy: &mut Policy, i: usize) -> runtime::Result<()> {
        match self {
            ObsSet::U8(v) => policy.act(&v[i % v.len()]).map(|_| ()),
            ObsSet::F32(v) => policy.act(&v[i % v.len()]).map(|_| ()),
        }
    }
}

/// Calls per second on `threads` threads, each with its own policy, for `seconds`.
fn calls_per_second(
    policy: &Policy,
    obs: &ObsSet,
    threads: usize,
    seconds: Seconds,
) -> anyhow::Result<f64> {
    let model = policy.model().clone();
    let total: usize = std::thread::scope(|s| -> anyhow::Result<usize> {
        let handles: Vec<_> = (0..threads)
            .map(|t| {
                let model = model.clone();
                s.spawn(move || -> runtime::Result<usize> {
                    let mut p = model.policy()?;
                    for i in 0..20 {
                        obs.act(&mut p, i + t)?;
                    }
                    let end = Instant::now() + seconds.duration();
                    let mut n = 0;
                    while Instant::now() < end {
                        obs.act(&mut p, n + t)?;
                        n += 1;
                    }
                    Ok(n)
                })
            })
            .collect();
        let mut sum = 0;
        for h in handles {
            sum += h
                .join()
                .map_err(|_| anyhow::anyhow!("benchmark thread panicked"))??;
        }
        Ok(sum)
    })?;
    Ok(total as f64 / seconds.get())
}

/// Runs the subcommand.
pub fn run(args: Args) -> anyhow::Result<()> {
    if args.runs < 2000 {
        bail!(
            "--runs {} is too few for a p99.9: use at least 2000",
            args.runs
        );
    }
    if args.runs > MAX_RUNS {
        bail!(
            "--runs {}: at most {MAX_RUNS} (each run's time is kept)",
            args.runs
        );
    }
    if args.warmup > MAX_RUNS {
        bail!("--warmup {}: at most {MAX_RUNS}", args.warmup);
    }
    if !(1..=MAX_THREADS).contains(&args.threads) {
        bail!("--threads {}: use 1 to {MAX_THREADS}", args.threads);
    }
    if args.batch == 0 {
        bail!("--batch must be at least 1");
    }
    let policy = args.model.load_batched(args.batch)?;
    let obs = ObsSet::new(&policy, 16);
    let mut latency_policy = policy.model().policy()?;
    latency_policy.set_intra_threads(args.intra_threads)?;
    for i in 0..args.warmup {
        obs.act(&mut latency_policy, i)?;
    }
    let mut nanos = Vec::with_capacity(args.runs);
    for i in 0..args.runs {
        let t = Instant::now();
        obs.act(&mut latency_policy, i)?;
        nanos.push(t.elapsed().as_nanos() as u64);
    }
    drop(latency_policy); // its team's threads would take cores from the throughput runs
    let s = Summary::of_nanos(&nanos);
    let per_call = args.batch as f64;
    let single = per_call * calls_per_second(&policy, &obs, 1, args.seconds)?;
    let multi = if args.threads > 1 {
        per_call * calls_per_second(&policy, &obs, args.threads, args.seconds)?
    } else {
        single
    };
    let report = Report {
        model: args.model.model.display().to_string(),
        engine: policy.info().engine.to_string(),
        kernels: policy.info().kernels.map(|k| k.name()),
        dense_weights: policy.info().dense_weights.name(),
        runs: s.runs,
        p50_ms: s.p50_ms,
        p90_ms: s.p90_ms,
        p99_ms: s.p99_ms,
        p999_ms: s.p999_ms,
        max_ms: s.max_ms,
        mean_ms: s.mean_ms,
        intra_threads: args.intra_threads,
        batch: args.batch,
        threads: args.threads,
        throughput_obs_per_s: multi,
        throughput_1_thread_obs_per_s: single,
    };
    if args.json {
        println!("{}", serde_json::to_string(&report)?);
    } else {
        let kernels = report
            .kernels
            .map(|k| format!(", {k} kernels"))
            .unwrap_or_default();
        let weights = match report.dense_weights {
            "f32" => String::new(),
            w => format!(", {w} dense weights"),
        };
        let on = match args.intra_threads {
            1 => "one thread".to_string(),
            n => format!("{n} threads per observation"),
        };
        let per_call = match args.batch {
            1 => "one observation".to_string(),
            n => format!("{n} observations"),
        };
        println!(
            "{} ({} engine{kernels}{weights}), {per_call} per call, {on}:",
            report.model, report.engine
        );
        print!(
            "{}",
            render_table(&[Row {
                name: "act".into(),
                summary: s
            }])
        );
        println!("throughput: {single:.0} obs/s on 1 thread");
        if args.threads > 1 {
            println!(
                "throughput: {multi:.0} obs/s on {} threads ({:.2}x)",
                args.threads,
                multi / single
            );
        }
    }
    Ok(())
}
