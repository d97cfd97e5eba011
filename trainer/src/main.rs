//! `trainer`: trains D3rQ (or the DrQ-v2 baseline) on DMC tasks, benchmarks its update,
//! prints resolved configurations, and exports trained policies to ONNX.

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
    /// GL backend for rendering: auto (a GPU's EGL device, else OSMesa), egl or osmesa.
    /// Sets D3RQ_GL, which actor and env worker processes inherit.
    #[arg(long, global = true, value_name = "auto|egl|osmesa")]
    gl: Option<mujoco::GlChoice>,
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
    /// Time one full update (batch 256, pixels by default) per compute variant, optionally
    /// against PyTorch in the same run.
    BenchUpdate(cli::bench_update::BenchArgs),
    /// What one actor step costs on one core, libtorch against the runtime's native engine:
    /// the policy's forward (batch 1) and a whole exploring step with the environment.
    BenchActing(cli::bench_acting::BenchActingArgs),
    /// What remote actors cost: bytes per episode on the wire, zstd ratio, encode/decode,
    /// episodes/s through a broker and the learner's ingest time per episode.
    BenchBroker(cli::bench_broker::BenchBrokerArgs),
    /// Where one pixel update's time goes: its phases, each encoder layer alone, and this
    /// CPU's matmul peaks, in one run.
    ProfileUpdate(cli::profile_update::ProfileArgs),
    /// Overlay the evaluation curves of runs (mean ± std over each group's seeds) beside a
    /// published reference; a table of returns at chosen frames, a PNG and optionally a CSV.
    Compare(cli::compare_cmd::CompareArgs),
    /// Export a run's policy (encoder + actor mean) to ONNX for the runtime.
    Export(cli::export_cmd::ExportArgs),
    /// Check that a faster precision (default: bf16 channels-last encoder) learns as f32 does:
    /// same batches side by side, against the spread that other batches cause.
    PrecisionCheck(cli::precision_check::PrecisionArgs),
    /// Record a few DrQ-v2 (scalar critic) updates on real pixel batches with everything
    /// needed to replay them through DrQ-v2's own update (trainer/bench/drqv2_parity.sh).
    ParityBundle(cli::parity_bundle::ParityBundleArgs),
    /// Serve one pixel env over stdin/stdout for an actor process (internal).
    #[command(name = trainer::env::ENV_WORKER_SUBCOMMAND, hide = true)]
    EnvWorker,
}

/// libgomp (libtorch's OpenMP) spins its idle threads by default; on a machine shared with
/// other work, or between the learner's big kernels and single-observation acting, the spinning
/// thread steals the core the environment, renderer and sampler need (measured here: a state run
/// with GIFs 66 s spinning, 21 s passive; the pixel update itself also got faster). The policy is
/// read when libgomp loads, before `main`, so the process re-executes itself once with it set.
/// An explicit OMP_WAIT_POLICY in the environment is respected.
fn ensure_passive_openmp() {
    use std::os::unix::process::CommandExt;
    if std::env::var_os("OMP_WAIT_POLICY").is_some() {
        return;
    }
    if let Ok(exe) = std::env::current_exe() {
        let error = std::process::Command::new(exe)
            .args(std::env::args_os().skip(1))
            .env("OMP_WAIT_POLICY", "PASSIVE")
            .exec();
        // exec returns only on failure; carry on with libgomp's default then.
        eprintln!("note: could not re-execute with OMP_WAIT_POLICY=PASSIVE ({error})");
    }
}

fn main() -> Result<()> {
    ensure_passive_openmp();
    if !trainer::memory::keep_freed_memory()
        && std::env::var_os(trainer::memory::KEEP_FREED_MEMORY_VAR).is_none()
    {
        eprintln!(
            "note: glibc refused the allocator settings; updates may run slower (page faults)"
        );
    }
    let cli = Cli::parse();
    if let Some(gl) = cli.gl {
        // Before any thread exists; read when the first renderer is made, here or in a worker.
        std::env::set_var(mujoco::gl::GL_ENV, gl.name());
    }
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
        Command::BenchUpdate(args) => cli::bench_update::run(args)?,
        Command::ProfileUpdate(args) => cli::profile_update::run(args)?,
        Command::BenchBroker(args) => cli::bench_broker::run(args)?,
        Command::BenchActing(args) => cli::bench_acting::run(args)?,
        Command::Export(args) => cli::export_cmd::run(args)?,
        Command::Compare(args) => cli::compare_cmd::run(args)?,
        Command::PrecisionCheck(args) => cli::precision_check::run(args)?,
        Command::ParityBundle(args) => cli::parity_bundle::run(args)?,
        // stdout carries the protocol: nothing else may print to it.
        Command::EnvWorker => {
            cli::stop_signals::ignore_in_env_worker();
            dmc::worker::serve(std::io::stdin().lock(), std::io::stdout().lock())?
        }
    }
    Ok(())
}
