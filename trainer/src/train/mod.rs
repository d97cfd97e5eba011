//! The training loop (D3RQ.md, "Exploration and schedule"): a run directory
//! with the resolved config, CSV logs, a learning curve and an evaluation GIF; DrQ-v2's
//! synchronous loop for one actor, N actor threads otherwise; checkpoints and resume.

pub mod acting;
mod background_eval;
mod clock;
mod distributed;
mod episode_source;
pub mod error;
pub mod eval;
mod loop_end;
mod progress;
mod ratio_gate;
mod replay_budget;
mod run_logs;
pub mod session;
pub mod stop;
mod sync_loop;

use std::path::{Path, PathBuf};

pub use error::TrainError;
pub use session::Session;
pub use stop::StopRequest;

use crate::config::Config;
use crate::env::make_env;

/// How to run.
#[derive(Debug, Clone)]
pub struct TrainOptions {
    /// The resolved configuration (for a resume: the run's, with any overrides applied).
    pub config: Config,
    /// Continue the run in this directory.
    pub resume: Option<PathBuf>,
    /// Show the progress bar (it hides itself when stderr is not a terminal).
    pub progress: bool,
    /// Redis URL of a broker through which remote actors (the `actor` binary) feed the run.
    pub broker: Option<String>,
    /// Set it (from a signal handler, another thread) to end the run at its next step with a
    /// checkpoint: [`train`] then returns [`TrainError::Stopped`].
    pub stop: StopRequest,
}

/// Trains; returns the run directory.
pub fn train(options: &TrainOptions) -> Result<PathBuf, TrainError> {
    let config = &options.config;
    if config.actors == 0 && options.broker.is_none() {
        return Err(crate::config::ConfigError::Value {
            key: "actors",
            reason: "0 local actors needs remote ones: pass --broker redis://HOST:PORT and start \
                     `actor --broker URL` where they should run"
                .into(),
        }
        .into());
    }
    // The training env of the synchronous loop doubles as the shape probe; with several
    // actors each builds its own on its thread, and this one only probes.
    let probe = make_env(config, false)?;
    let mut session = Session::open(
        config.clone(),
        options.resume.as_deref(),
        probe.as_ref(),
        options.progress,
    )?;
    let result = if config.actors == 1 && options.broker.is_none() {
        sync_loop::run(&mut session, probe, &options.stop)
    } else {
        drop(probe);
        distributed::run(&mut session, options.broker.as_deref(), &options.stop)
    };
    // However the loop ended: the GIF being written is finished, and the bar.
    session.join_gif_writer();
    session.progress().finish();
    result?;
    Ok(session.dir().to_path_buf())
}

/// Reads the configuration of the run in `dir` (its `config.toml`).
pub fn run_config(dir: &Path) -> Result<Config, TrainError> {
    let path = dir.join(crate::run_dir::CONFIG_FILE);
    if !path.exists() {
        return Err(TrainError::Resume {
            path: dir.to_path_buf(),
            reason: format!(
                "no {} in it; pass a run directory (runs/<task>/<stamp>_s<seed>)",
                crate::run_dir::CONFIG_FILE
            ),
        });
    }
    Ok(Config::from_file(&path)?)
}
