//! Errors of a training run.

use std::path::PathBuf;

use crate::agent::AgentStateError;
use crate::checkpoint::CheckpointError;
use crate::config::ConfigError;
use crate::container::ContainerError;
use crate::device::DeviceError;
use crate::env::EnvError;
use crate::fsio::WriteError;
use crate::replay::{EpisodeShapeError, PrefetchError, ReplayError};

/// Why training stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// Bad configuration.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The device cannot be used.
    #[error(transparent)]
    Device(#[from] DeviceError),
    /// The environment failed.
    #[error("environment: {0}")]
    Env(#[from] EnvError),
    /// libtorch failed.
    #[error("libtorch: {0}")]
    Torch(#[from] tch::TchError),
    /// An actor on the runtime failed (its env, its policy version, or its episode).
    #[error("acting: {0}")]
    Acting(#[from] acting::ActError),
    /// A policy version could not be exported for the runtime.
    #[error("policy version for the runtime: {0}")]
    Export(#[from] crate::export::ExportError),
    /// The runtime refused a policy version.
    #[error("runtime: {0}")]
    Runtime(#[from] runtime::RuntimeError),
    /// The replay refused an episode.
    #[error(transparent)]
    Replay(#[from] ReplayError),
    /// An episode step had the wrong shape (a bug).
    #[error(transparent)]
    Episode(#[from] EpisodeShapeError),
    /// The sampler thread failed.
    #[error(transparent)]
    Prefetch(#[from] PrefetchError),
    /// A checkpoint could not be written or read.
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    /// A saved replay could not be read.
    #[error(transparent)]
    SavedReplay(#[from] ContainerError),
    /// The checkpoint does not fit this agent.
    #[error(transparent)]
    AgentState(#[from] AgentStateError),
    /// A file could not be written.
    #[error(transparent)]
    Write(#[from] WriteError),
    /// Another trainer is writing the run directory.
    #[error(transparent)]
    Locked(#[from] crate::run_lock::LockError),
    /// `--resume` got something that is not a run directory.
    #[error("--resume {path}: {reason}")]
    Resume {
        /// The path given.
        path: PathBuf,
        /// What is missing.
        reason: String,
    },
    /// The replay would not fit in memory.
    #[error(
        "the replay would need {needed_gb:.1} GB for this run ({transitions} transitions × \
         {bytes_per} B), more than the {available_gb:.1} GB available; lower it with --set \
         replay_capacity=N (N ≈ {suggest} fits)"
    )]
    ReplayTooLarge {
        /// GB the replay would reach.
        needed_gb: f64,
        /// GB available.
        available_gb: f64,
        /// Transitions it would hold.
        transitions: u64,
        /// Bytes per transition.
        bytes_per: usize,
        /// A capacity that fits.
        suggest: u64,
    },
    /// An actor failed during the run; the learner, its counters and (with `save_replay`) the
    /// replay were checkpointed first, so nothing learnt is lost.
    #[error(
        "actor {actor}: {message}\nThe run stopped with a checkpoint at frame {frame}; once the \
         cause is fixed, continue it with `trainer train --resume {}`",
        dir.display()
    )]
    ActorStopped {
        /// Actor index.
        actor: usize,
        /// Its error.
        message: String,
        /// The frame of the checkpoint written.
        frame: u64,
        /// The run directory.
        dir: PathBuf,
    },
    /// The broker failed (unreachable past its retry window, refused the login, ...).
    #[error(transparent)]
    Broker(#[from] crate::broker::BrokerError),
    /// The broker stayed unreachable; the learner was checkpointed first.
    #[error(
        "{message}\nThe run stopped with a checkpoint at frame {frame}; once the broker is back, \
         continue it with `trainer train --resume {} --broker URL`",
        dir.display()
    )]
    BrokerStopped {
        /// The broker's error.
        message: String,
        /// The frame of the checkpoint written.
        frame: u64,
        /// The run directory.
        dir: std::path::PathBuf,
    },
    /// The evaluation beside training failed (its environment or policy).
    #[error("evaluation: {0}")]
    Evaluation(String),
    /// The evaluation beside training failed; the learner was checkpointed first.
    #[error(
        "evaluation: {message}\nThe run stopped with a checkpoint at frame {frame}; once the \
         cause is fixed, continue it with `trainer train --resume {}`",
        dir.display()
    )]
    EvaluationStopped {
        /// Its error.
        message: String,
        /// The frame of the checkpoint written.
        frame: u64,
        /// The run directory.
        dir: PathBuf,
    },
    /// The run was asked to stop ([`crate::train::StopRequest`]: Ctrl-C, SIGTERM) and did,
    /// with a checkpoint of where it was.
    #[error(
        "stopped on request at frame {frame}, with a checkpoint of everything so far; continue \
         with `trainer train --resume {}{}`",
        dir.display(),
        if *broker { " --broker URL" } else { "" }
    )]
    Stopped {
        /// The frame of the checkpoint written.
        frame: u64,
        /// The run directory.
        dir: PathBuf,
        /// The run took episodes from a broker (the resume needs `--broker` again).
        broker: bool,
    },
    /// A stop request ended a wait for the broker before training began.
    #[error("{message}\n{}", stopped_waiting_hint(dir, *checkpointed))]
    StoppedWaiting {
        /// What was waited for.
        message: String,
        /// The run directory.
        dir: PathBuf,
        /// The run has a checkpoint (a resumed one): it is kept as it was.
        checkpointed: bool,
    },
    /// An actor thread failed.
    #[error("actor {actor}: {message}")]
    Actor {
        /// Actor index.
        actor: usize,
        /// Its error.
        message: String,
    },
}

fn stopped_waiting_hint(dir: &std::path::Path, checkpointed: bool) -> String {
    if checkpointed {
        format!(
            "Nothing was trained in this session and the run's checkpoint is as it was; once the \
             broker is up, continue with `trainer train --resume {} --broker URL`",
            dir.display()
        )
    } else {
        format!(
            "Nothing was trained yet, so the new run {} has no checkpoint to resume (remove it); \
             once the broker is up, start the run again",
            dir.display()
        )
    }
}
