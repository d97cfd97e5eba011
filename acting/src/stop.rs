//! A request, shared between threads, to stop at the next step: the trainer's loops, its
//! actors and every wait for the broker look at one (`trainer::train::stop` says what a stop
//! keeps).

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
