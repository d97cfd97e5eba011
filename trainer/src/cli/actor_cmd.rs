//! `trainer actor --broker URL`: act for a run on another machine (see `trainer::broker`).

use std::time::Duration;

use anyhow::{Context, Result};
use clap::Args;

use trainer::broker::{run_actor, ActorOptions};

/// Options of `trainer actor`.
#[derive(Debug, Args)]
pub struct ActorArgs {
    /// The learner's broker, as given to `trainer train --broker`.
    #[arg(long, value_name = "URL")]
    broker: String,
    /// The run to join (task/stamp_sSEED, printed by the learner); default: the run started
    /// last on the broker.
    #[arg(long, value_name = "ID")]
    run: Option<String>,
    /// Seconds to wait for a learner that is not, or no longer, running (and to retry an
    /// unreachable broker) before exiting.
    #[arg(long, default_value_t = 120.0, value_name = "SECONDS")]
    learner_timeout: f64,
    /// libtorch threads for the policy.
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// Seconds between looks for newer weights within an episode (also fetched between
    /// episodes). Each fetch moves the whole policy: ≈ 12 MB for the default pixel agent.
    #[arg(long, default_value_t = 1.0, value_name = "SECONDS")]
    weights_every: f64,
}

/// Joins the run and acts until it finishes.
pub fn run(args: ActorArgs) -> Result<()> {
    for (flag, v) in [
        ("--learner-timeout", args.learner_timeout),
        ("--weights-every", args.weights_every),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            anyhow::bail!("{flag} {v}: give a number of seconds ≥ 0");
        }
    }
    let options = ActorOptions {
        url: args.broker,
        run: args.run,
        learner_timeout: Duration::from_secs_f64(args.learner_timeout),
        threads: args.threads,
        weights_every: Duration::from_secs_f64(args.weights_every),
    };
    let summary = run_actor(&options, &mut |line| eprintln!("{line}")).context("actor failed")?;
    println!(
        "{} actor {} episodes {}",
        summary.run, summary.actor, summary.episodes
    );
    Ok(())
}
