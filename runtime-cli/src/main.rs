//! `runtime`: run d3rq policies from the command line.
//!
//! * `runtime infer --model FILE --obs RAW --count N`: outputs for observations in a raw file.
//! * `runtime bench --model FILE [--threads N] [--runs N] [--json]`: latency and throughput.
//! * `runtime profile --model FILE`: where the time goes, per step.
//! * `runtime run --model FILE [--episodes N] [--hz F | --fast] [--gif out.gif]`: drive the
//!   policy's simulated task in a fixed-rate control loop.

mod cli;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "runtime",
    version,
    about = "d3rq policy runtime (native kernels, tract-onnx fallback; no libtorch)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Print the policy's output for each observation of a raw file, one JSON array per line.
    Infer(cli::infer::Args),
    /// Measure single-observation latency percentiles and throughput.
    Bench(cli::bench::Args),
    /// Time each step of the program (or each tract node) over many runs.
    Profile(cli::profile::Args),
    /// Run the policy on its simulated task in a fixed-rate control loop.
    #[cfg(feature = "sim")]
    Run(cli::run::Args),
}

fn main() -> anyhow::Result<()> {
    // Output piped into `head` and the like should end the program quietly, as for other
    // command-line tools, instead of panicking on the closed pipe (Rust ignores SIGPIPE).
    // SAFETY: restoring the default disposition of SIGPIPE at the start of `main`, before any
    // thread is spawned; no handler is installed.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    match Cli::parse().command {
        Command::Infer(a) => cli::infer::run(a),
        Command::Bench(a) => cli::bench::run(a),
        Command::Profile(a) => cli::profile::run(a),
        #[cfg(feature = "sim")]
        Command::Run(a) => cli::run::run(a),
    }
}
