//! `actor --broker URL`: act for a run whose learner trains with `trainer train --broker URL`,
//! from any machine that reaches the broker. No libtorch: the policy runs on the runtime.
//!
//! A signal (Ctrl-C, SIGTERM) ends it at once, as its default action: an actor has nothing to
//! save (the learner keeps the episodes sent; the one in progress is dropped, and a restarted
//! actor starts a new one), and the default action skips the exit handlers, which could hang
//! on OSMesa's threads while another thread renders.

use anyhow::{Context, Result};
use clap::Parser;
use runtime::flags::{FlagError, Seconds};

use actor::{run_actor, ActorOptions};

/// Act for a learner's run through its broker: the run's task, exploration and each policy
/// version come from there.
#[derive(Debug, Parser)]
#[command(name = "actor", version)]
struct Args {
    /// The learner's broker, as given to `trainer train --broker`
    /// (redis://[:PASSWORD@]HOST:PORT[/DB]).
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
    /// Seconds between looks for a newer policy version within an episode (one is also
    /// fetched between episodes). Each fetch moves the whole policy: ≈ 12 MB for the default
    /// pixel agent.
    #[arg(long, default_value = "1", value_name = "SECONDS", value_parser = seconds, allow_negative_numbers = true)]
    policy_every: Seconds,
    /// GL backend for rendering pixel tasks: auto (a GPU's EGL device, else OSMesa), egl or
    /// osmesa.
    #[arg(long, value_name = "auto|egl|osmesa")]
    gl: Option<mujoco::GlChoice>,
}

fn main() -> Result<()> {
    let args = Args::parse();
    if let Some(gl) = args.gl {
        // Before any thread exists; read when the renderer is made.
        std::env::set_var(mujoco::gl::GL_ENV, gl.name());
    }
    let options = ActorOptions {
        url: args.broker,
        run: args.run,
        learner_timeout: args.learner_timeout.duration(),
        policy_every: args.policy_every.duration(),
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
