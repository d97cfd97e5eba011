//! `dmc`: the DeepMind Control Suite from the command line — list the tasks, roll one out
//! as JSON lines, render frames and GIFs, and benchmark the simulator.

mod bench;
mod rollout;

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "dmc",
    version,
    about = "The DeepMind Control Suite on MuJoCo 2.2, natively"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    /// GL backend for rendering: auto (a GPU's EGL device, else OSMesa), egl or osmesa.
    /// Sets D3RQ_GL, which worker processes inherit.
    #[arg(long, global = true, value_name = "auto|egl|osmesa")]
    gl: Option<mujoco::GlChoice>,
}

#[derive(Subcommand)]
enum Command {
    /// List the tasks with their observation and action sizes.
    List,
    /// Roll out a task, printing one JSON line per control step (the first is the reset).
    Rollout(rollout::RolloutArgs),
    /// Render a task's frame after N random steps to a PNG (and optionally the steps as a GIF).
    Render(rollout::RenderArgs),
    /// Benchmark physics, rendering and environments; prints a table.
    Bench(bench::BenchArgs),
    /// Serve one pixel env over stdin/stdout for `VecPixelEnv::spawn_processes` (internal).
    #[command(hide = true)]
    Worker,
}

/// The XML folder: `--xml-dir`, else our own `xml/`.
pub fn xml_dir(arg: &Option<PathBuf>) -> PathBuf {
    arg.clone().unwrap_or_else(dmc::env::default_xml_dir)
}

fn list() -> Result<()> {
    println!(
        "{:28} {:>4} {:>4} {:>9}  observation",
        "task", "obs", "act", "control"
    );
    let dir = dmc::env::default_xml_dir();
    for def in dmc::suite::all() {
        let env = dmc::Env::new(def, &dir).with_context(|| format!("loading {}", def.name()))?;
        let entries: Vec<String> = env
            .observation_spec()
            .entries
            .iter()
            .map(|e| format!("{}{:?}", e.name, e.shape))
            .collect();
        println!(
            "{:28} {:>4} {:>4} {:>8.3}s  {}",
            def.name(),
            env.observation_spec().len,
            env.action_spec().len(),
            env.control_timestep(),
            entries.join(" ")
        );
    }
    Ok(())
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    if let Some(gl) = cli.gl {
        // Before any thread exists; read when the first renderer is made, here or in a worker.
        std::env::set_var(mujoco::gl::GL_ENV, gl.name());
    }
    match cli.command {
        Command::List => list(),
        Command::Rollout(args) => rollout::rollout(args),
        Command::Render(args) => rollout::render(args),
        Command::Bench(args) => bench::bench(args),
        // stdout carries the protocol: nothing else may print to it.
        Command::Worker => Ok(dmc::worker::serve(
            std::io::stdin().lock(),
            std::io::stdout().lock(),
        )?),
    }
}
