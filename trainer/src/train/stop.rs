//! Ending a run early without losing it. A [`StopRequest`] is a flag the training loops look
//! at every agent step (the learner's loop with `--actors N`); once it is set they stop at the
//! next step, keep the episodes in progress in the replay (cut short there, as a time limit
//! cuts an episode: the last transition is not terminal, so nothing is bootstrapped wrongly),
//! write a checkpoint and return [`crate::train::TrainError::Stopped`]. `trainer train` sets
//! it on SIGINT, SIGTERM and SIGHUP, so Ctrl-C, `kill`, `timeout` and a closing terminal all
//! leave a run that `--resume` continues from where it was, not from its last periodic
//! checkpoint.
//!
//! An evaluation in progress (on the learner's thread with `--actors 1`, beside training
//! otherwise) finishes first and is logged: at most `eval_episodes` episodes.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// A request, shared between threads, to end a run at its next step with a checkpoint.
#[derive(Debug, Clone, Default)]
pub struct StopRequest(Arc<AtomicBool>);

impl StopRequest {
    /// A request not made yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Asks the run to stop (safe to call from any thread, more than once).
    pub fn request(&self) {
        self.0.store(true, Ordering::Relaxed);
    }

    /// Whether a stop was asked for.
    pub fn is_requested(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }
}
