//! `trainer`: trains D3rQ (or the DrQ-v2 baseline) on DMC tasks, exports trained policies to
//! ONNX, compares runs and prints resolved configurations. The research commands (update
//! benchmarks and profiles, precision and parity checks) are `trainer-lab`'s.

mod cli;

use anyhow::Result;
use clap::{Parser, Subcommand};

use cli::config_args::ConfigArgs;
use trainer::config::Config;

#[derive(Parser)]
#[command(name = "trainer", version, about = "D3rQ trainer (tch / libtorch)")]
struct Cli {
    #[command(subcommand)]
    command: Command,
    #[command(flatten)]
    gl: trainer::binaries::GlFlag,
}

#[derive(Subcommand)]
enum Command {
    /// Train D3rQ (or `--critic scalar`: DrQ-v2) on a DMC task; `--resume RUN_DIR` continues.
    Train(cli::train_cmd::TrainArgs),
    /// Moved: the remote actor is its own binary, `actor --broker URL`, with no libtorch.
    #[command(hide = true)]
    Actor {
        /// Whatever was given, repeated in the message.
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
    /// Print the resolved configuration (defaults, overlays, file, --set, flags) as TOML.
    Config(ConfigArgs),
    /// Overlay the evaluation curves of runs (mean ± std over each group's seeds) beside a
    /// published reference; a table of returns at chosen frames, a PNG and optionally a CSV.
    Compare(cli::compare_cmd::CompareArgs),
    /// Many runs with interval estimates (rliable's conventions): mean, median and IQM with
    /// stratified-bootstrap 95 % intervals per evaluation frame, performance profiles and the
    /// probability of improvement; Markdown, PNG and CSV.
    Report(cli::report_cmd::ReportArgs),
    /// Export a run's policy (encoder + actor mean) to ONNX for the runtime.
    Export(cli::export_cmd::ExportArgs),
    /// Serve one pixel env over stdin/stdout for an actor process (internal).
    #[command(name = trainer::env::ENV_WORKER_SUBCOMMAND, hide = true)]
    EnvWorker,
    /// Moved to `trainer-lab` (any other unknown command is refused as clap would).
    #[command(external_subcommand)]
    Other(Vec<String>),
}

/// The research commands that moved to `trainer-lab`.
const LAB_COMMANDS: [&str; 6] = [
    "bench-update",
    "profile-update",
    "precision-check",
    "parity-bundle",
    "bench-acting",
    "bench-broker",
];

fn main() -> Result<()> {
    trainer::binaries::start_process();
    let cli = Cli::parse();
    cli.gl.apply();
    let result = dispatch(cli.command);
    if result.is_err() {
        // Threads still writing (a GIF encoder) would leave their temporaries as the process
        // ends: remove them, and let no new one start.
        let _cleanup = trainer::temp_file::remove_all_for_exit();
        return result;
    }
    result
}

fn dispatch(command: Command) -> Result<()> {
    match command {
        Command::Train(args) => cli::train_cmd::run(args)?,
        Command::Actor { args } => anyhow::bail!(
            "the remote actor is its own binary now, with no libtorch: `actor {}` (build it \
             with `cargo build --release -p actor`: target/release/actor; README, \
             \"On many machines\")",
            // Its one renamed flag, so the line can be copied as it is.
            args.iter()
                .map(|a| a.replace("--weights-every", "--policy-every"))
                .collect::<Vec<_>>()
                .join(" ")
        ),
        Command::Config(args) => {
            let config = Config::resolve(&args.layers())?;
            print!("{}", config.to_toml());
        }
        Command::Export(args) => cli::export_cmd::run(args)?,
        Command::Compare(args) => cli::compare_cmd::run(args)?,
        Command::Report(args) => cli::report_cmd::run(args)?,
        // stdout carries the protocol: nothing else may print to it.
        Command::EnvWorker => {
            trainer::binaries::stop_signals::ignore_in_env_worker();
            dmc::worker::serve(std::io::stdin().lock(), std::io::stdout().lock())?
        }
        Command::Other(args) => {
            let name = args.first().map(String::as_str).unwrap_or_default();
            if LAB_COMMANDS.contains(&name) {
                anyhow::bail!(
                    "`{name}` is a research command, in `trainer-lab` now: `trainer-lab {}` \
                     (built beside `trainer`: target/release/trainer-lab)",
                    args.join(" ")
                );
            }
            anyhow::bail!(
                "unrecognized subcommand '{name}': the commands are train, export, compare, report \
                 and config (`trainer --help`); the research commands are `trainer-lab`'s"
            );
        }
    }
    Ok(())
}
