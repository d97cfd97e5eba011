//! `trainer actor --broker URL`: act for a run on another machine (see `trainer::broker`).

use anyhow::{Context, Result};
use clap::Args;
use runtime::flags::{FlagError, Seconds};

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
    #[arg(long, default_value = "120", value_name = "SECONDS", value_parser = seconds, allow_negative_numbers = true)]
    learner_timeout: Seconds,
    /// libtorch threads for turning each weights version into the runtime's graph (the policy
    /// itself acts on the runtime's native engine, one thread).
    #[arg(long, default_value_t = 1, value_parser = super::bounded::count(1, super::bounded::MAX_THREADS))]
    threads: usize,
    /// Seconds between looks for newer weights within an episode (also fetched between
    /// episodes). Each fetch moves the whole policy: ≈ 12 MB for the default pixel agent.
    #[arg(long, default_value = "1", value_name = "SECONDS", value_parser = seconds, allow_negative_numbers = true)]
    weights_every: Seconds,
}

/// Joins the run and acts until it finishes.
pub fn run(args: ActorArgs) -> Result<()> {
    // Nothing of an actor's is worth a checkpoint: the learner keeps the episodes sent, and
    // the one in progress is dropped (a resumed actor starts a new one).
    super::stop_signals::quit_on_signal("actor (its episode in progress dropped)")?;
    let options = ActorOptions {
        url: args.broker,
        run: args.run,
        learner_timeout: args.learner_timeout.duration(),
        threads: args.threads,
        weights_every: args.weights_every.duration(),
    };
    let summary = run_actor(&options, &mut |line| eprintln!("{line}")).context("actor failed")?;
    println!(
        "{} actor {} episodes {}",
        summary.run, summary.actor, summary.episodes
    );
    Ok(())
}

/// [`Seconds::parse`], the value named as typed (`1e300`, not its 301 digits).
fn seconds(s: &str) -> Result<Seconds, String> {
    let v: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("`{s}` is not a number"))?;
    Seconds::new(v).map_err(|e| {
        FlagError {
            value: s.trim().to_string(),
            ..e
        }
        .to_string()
    })
}
