//! The error type of the suite.

use crate::rng::RngError;

/// What can go wrong when building, resetting or stepping a task.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// MuJoCo failed (model load, a fatal error in a call, rendering).
    #[error(transparent)]
    Mujoco(#[from] mujoco::Error),
    /// The simulation became invalid: MuJoCo raised warnings during a step. This is
    /// dm_control's `PhysicsError`; the episode cannot continue and the env must be reset.
    #[error("physics became invalid at t={time:.4}s ({warnings}); reset the environment")]
    Physics {
        /// The warning kinds raised, e.g. "BadQacc".
        warnings: String,
        /// Simulation time when it happened.
        time: f64,
    },
    /// An action of the wrong length or with NaN/infinite values. Nothing was changed.
    #[error("bad action for {task}: {reason}")]
    BadAction {
        /// The task's name.
        task: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A task name that the suite does not have.
    #[error("unknown task '{name}'; known tasks: {known}")]
    UnknownTask {
        /// The name asked for.
        name: String,
        /// The task names.
        known: String,
    },
    /// A model that dm_control builds in code could not be built from its template.
    #[error(transparent)]
    Model(#[from] crate::models::ModelError),
    /// The random generator refused an argument.
    #[error(transparent)]
    Rng(#[from] RngError),
    /// A model file or folder that is missing.
    #[error("model {what} not found at {path}: pass the folder holding the DMC XMLs (the repository's xml/), e.g. --xml-dir xml")]
    ModelNotFound {
        /// The file that was looked for.
        what: String,
        /// Where it was looked for.
        path: String,
    },
    /// A task's reset could not find a valid initial state (e.g. without contacts).
    #[error("{task}: {reason}")]
    Reset {
        /// The task's name.
        task: String,
        /// Why.
        reason: String,
    },
    /// Pixel env options outside what can be built (checked before anything is allocated).
    #[error("pixel env options: {0}")]
    PixelOptions(String),
    /// A worker of a vectorised env (thread or process) could not start, died, or answered
    /// what the protocol does not allow.
    #[error("{worker}: {reason}")]
    Worker {
        /// Which worker: task, index and, for processes, pid.
        worker: String,
        /// What happened, and the fix where there is one.
        reason: String,
    },
    /// A task wrote a different number of observation values than its spec declares (a bug).
    #[error("{task}: observation has {got} values, its spec declares {expected}")]
    ObservationSize {
        /// The task's name.
        task: String,
        /// Values written.
        got: usize,
        /// Values declared.
        expected: usize,
    },
    /// Writing an output file (frame, GIF) failed.
    #[error("cannot write {path}: {reason}")]
    Write {
        /// The file.
        path: String,
        /// Why.
        reason: String,
    },
}

/// Shorthand for results of this crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;
