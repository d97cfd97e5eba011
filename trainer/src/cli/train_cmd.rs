//! `trainer train`: a new run, or `--resume RUN_DIR` to continue one.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;

use super::config_args::ConfigArgs;
use trainer::binaries::stop_signals;
use trainer::config::Config;
use trainer::train::{run_config, train, StopRequest, TrainError, TrainOptions};

/// Options of `trainer train`.
#[derive(Debug, Args)]
pub struct TrainArgs {
    #[command(flatten)]
    config: ConfigArgs,
    /// Continue the run in this directory from its last checkpoint. Its config.toml is used;
    /// flags and --set given here override it (e.g. --frames to train longer).
    #[arg(long, value_name = "RUN_DIR")]
    resume: Option<PathBuf>,
    /// No progress bar.
    #[arg(long)]
    no_progress: bool,
    /// Publish the run to this Redis broker and take episodes from remote actors
    /// (`actor --broker URL` on any machine), e.g. redis://10.0.0.2:6379/0 or
    /// redis://:PASSWORD@HOST:PORT. Not stored in the run: give it again with --resume.
    #[arg(long, value_name = "URL")]
    broker: Option<String>,
}

/// Runs training and prints the run directory; stopped by a signal, it says how to resume
/// and exits with 128 + the signal's number.
pub fn run(args: TrainArgs) -> Result<()> {
    let config = match &args.resume {
        None => Config::resolve(&args.config.layers())?,
        Some(dir) => {
            let base = run_config(dir)?;
            let config = base.with_overrides(&args.config.sets, &args.config.flags())?;
            same_run(dir, &base, &config)?;
            if args.config.file.is_some() {
                anyhow::bail!("--config cannot be combined with --resume: the run's config.toml is used; override keys with --set");
            }
            config
        }
    };
    let stop = StopRequest::new();
    stop_signals::install(&stop)?;
    let options = TrainOptions {
        config,
        resume: args.resume.clone(),
        progress: !args.no_progress,
        broker: args.broker.clone(),
        stop,
    };
    let result = train(&options);
    if let Err(e @ (TrainError::Stopped { dir, .. } | TrainError::StoppedWaiting { dir, .. })) =
        &result
    {
        eprintln!("{e}");
        println!("{}", dir.display());
        std::process::exit(stop_signals::exit_status().unwrap_or(1));
    }
    let dir = result.context("training failed")?;
    println!("{}", dir.display());
    Ok(())
}

/// A resume continues the run's own task and observations: other ones would meet its weights
/// as a shape error.
fn same_run(dir: &std::path::Path, run: &Config, resumed: &Config) -> Result<()> {
    let differs = |what: &str, theirs: String, ours: String| {
        anyhow::anyhow!(
            "--resume {}: the run is for {what} {theirs}, not {ours}; drop --{what} (and any \
             --set {what}=) to continue it, or start a new run (without --resume) for {ours}",
            dir.display()
        )
    };
    if run.task != resumed.task {
        return Err(differs("task", run.task.clone(), resumed.task.clone()));
    }
    if run.obs != resumed.obs {
        let name = |o: trainer::config::ObsMode| format!("{o:?}").to_lowercase();
        return Err(differs("obs", name(run.obs), name(resumed.obs)));
    }
    Ok(())
}
