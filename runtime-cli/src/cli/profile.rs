//! `runtime profile`: time per step of the native program, or per node of tract's plan.

use super::bench::ObsSet;
use super::ModelArgs;
use runtime::EngineKind;
use std::time::Instant;
use tract_onnx::prelude::*;

/// Arguments of `runtime profile`.
#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    model: ModelArgs,
    /// Runs to take the per-step medians over (1 to 100000).
    #[arg(long, default_value_t = 1000)]
    runs: usize,
}

/// The most runs a profile keeps (every step's time of every run is kept for the medians).
const MAX_RUNS: usize = 100_000;

/// Runs the subcommand.
pub fn run(args: Args) -> anyhow::Result<()> {
    if !(1..=MAX_RUNS).contains(&args.runs) {
        anyhow::bail!(
            "--runs {}: profile 1 to {MAX_RUNS} runs (the medians need at least one)",
            args.runs
        );
    }
    let mut policy = args.model.load()?;
    let obs = ObsSet::new(&policy, 16);
    for i in 0..200 {
        obs.act(&mut policy, i)?;
    }
    let bytes: Vec<u8> = match &obs {
        ObsSet::U8(v) => v[0].clone(),
        ObsSet::F32(_) => Vec::new(),
    };
    let model = policy.model().clone();
    let rows: Vec<(String, f64)> = match policy.info().engine {
        EngineKind::Native => {
            let program = model.program().expect("native program");
            let mut per = vec![Vec::with_capacity(args.runs); program.steps.len()];
            for _ in 0..args.runs {
                let mut t = Instant::now();
                policy.run_observed(&bytes, |i| {
                    let now = Instant::now();
                    per[i].push((now - t).as_secs_f64());
                    t = now;
                });
            }
            program
                .labels
                .iter()
                .cloned()
                .zip(per.into_iter().map(median))
                .collect()
        }
        EngineKind::Tract => {
            let tract = model.tract().expect("tract engine");
            let mut state = tract.state()?;
            let input = match &obs {
                ObsSet::U8(v) => tract.input_tensor(Some(&v[0]), None)?,
                ObsSet::F32(v) => tract.input_tensor(None, Some(&v[0]))?,
            };
            let nodes = tract.plan().model().nodes();
            let mut per = vec![0.0f64; nodes.len()];
            for _ in 0..args.runs {
                state.run_plan_with_eval(
                    tvec!(input.clone().into()),
                    |ctx, st, node, inputs| {
                        let t = Instant::now();
                        let r = tract_onnx::tract_core::plan::eval(ctx, st, node, inputs);
                        per[node.id] += t.elapsed().as_secs_f64();
                        r
                    },
                )?;
            }
            nodes
                .iter()
                .map(|n| format!("{} ({})", n.name, n.op().name()))
                .zip(per)
                .collect()
        }
    };
    let total: f64 = rows.iter().map(|r| r.1).sum();
    println!("median per step over {} runs", args.runs);
    println!("{:>9} {:>6}  step", "ms", "share");
    for (name, t) in rows.iter().filter(|r| r.1 / total > 0.001) {
        println!("{:>9.4} {:>5.1}%  {name}", t * 1e3, 100.0 * t / total);
    }
    println!("{:>9.4} {:>5.1}%  sum of medians", total * 1e3, 100.0);
    Ok(())
}

/// Median of per-run seconds (0 for a step that never ran). Medians, not means: a run
/// preempted by another process lands in one step's tail instead of every average.
fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    v[v.len() / 2]
}
