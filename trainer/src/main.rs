//! `trainer`: trains D3rQ (or the DrQ-v2 baseline) on DMC tasks, benchmarks its update, and
//! prints resolved configurations.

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
}

#[derive(Subcommand)]
enum Command {
    /// Print the resolved configuration (defaults, overlays, file, --set, flags) as TOML.
    Config(ConfigArgs),
    /// Time one full update (batch 256, pixels by default) per compute variant, optionally
    /// against PyTorch in the same run.
    BenchUpdate(cli::bench_update::BenchArgs),
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Config(args) => {
            let config = Config::resolve(&args.layers())?;
            print!("{}", config.to_toml());
        }
        Command::BenchUpdate(args) => cli::bench_update::run(args)?,
    }
    Ok(())
}
