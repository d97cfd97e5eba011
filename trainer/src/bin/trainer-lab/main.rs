//! `trainer-lab`: the research commands, apart from the product `trainer` — how fast the
//! update is and where its time goes, whether a precision learns as f32 does, bundles that
//! replay our updates through DrQ-v2's own code, and what acting and remote actors cost. They
//! share the trainer's library; what a user trains and ships with stays in `trainer`.

mod bench_acting;
mod bench_broker;
mod bench_update;
mod native_layers;
mod parity_bundle;
mod precision_check;
mod profile_update;

use anyhow::Result;
use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "trainer-lab",
    version,
    about = "d3rq's research commands: update benchmarks and profiles, precision and parity checks, acting and broker benchmarks"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    #[command(flatten)]
    gl: trainer::binaries::GlFlag,
}

#[derive(Subcommand)]
enum Command {
    /// Time one full update (batch 256, pixels by default) per compute variant, optionally
    /// against PyTorch in the same run.
    BenchUpdate(bench_update::BenchArgs),
    /// Where one pixel update's time goes: its phases, each encoder layer alone, and this
    /// CPU's matmul peaks, in one run.
    ProfileUpdate(profile_update::ProfileArgs),
    /// Check that a faster precision (default: bf16 channels-last encoder) learns as f32 does:
    /// same batches side by side, against the spread that other batches cause.
    PrecisionCheck(precision_check::PrecisionArgs),
    /// Record a few DrQ-v2 (scalar critic) updates on real pixel batches with everything
    /// needed to replay them through DrQ-v2's own update (trainer/bench/drqv2_parity.sh).
    ParityBundle(parity_bundle::ParityBundleArgs),
    /// What one actor step costs on one core, libtorch against the runtime's native engine:
    /// the policy's forward (batch 1) and a whole exploring step with the environment.
    BenchActing(bench_acting::BenchActingArgs),
    /// What remote actors cost: bytes per episode on the wire, zstd ratio, encode/decode,
    /// episodes/s through a broker and the learner's ingest time per episode.
    BenchBroker(bench_broker::BenchBrokerArgs),
}

fn main() -> Result<()> {
    trainer::binaries::start_process();
    let cli = Cli::parse();
    cli.gl.apply();
    let result = match cli.command {
        Command::BenchUpdate(args) => bench_update::run(args),
        Command::ProfileUpdate(args) => profile_update::run(args),
        Command::PrecisionCheck(args) => precision_check::run(args),
        Command::ParityBundle(args) => parity_bundle::run(args),
        Command::BenchActing(args) => bench_acting::run(args),
        Command::BenchBroker(args) => bench_broker::run(args),
    };
    if result.is_err() {
        // Threads still writing would leave their temporaries as the process ends.
        let _cleanup = trainer::temp_file::remove_all_for_exit();
    }
    result
}
