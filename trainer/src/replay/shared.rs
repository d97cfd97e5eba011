//! The replay as the learner, its sampler thread and the local actor threads share it: one
//! lock, and one error for a lock a panicking thread left poisoned.

use std::sync::{Arc, RwLock, RwLockReadGuard, RwLockWriteGuard};

use super::{PrefetchError, Replay};

/// A replay behind one lock; clones share it.
#[derive(Debug, Clone)]
pub struct SharedReplay(Arc<RwLock<Replay>>);

impl SharedReplay {
    /// Shares `replay`.
    pub fn new(replay: Replay) -> Self {
        Self(Arc::new(RwLock::new(replay)))
    }

    /// Reads it (the sampler thread draws concurrently).
    pub fn read(&self) -> Result<RwLockReadGuard<'_, Replay>, PrefetchError> {
        self.0.read().map_err(|_| PrefetchError::Poisoned)
    }

    /// Writes it (an episode in, for one).
    pub fn write(&self) -> Result<RwLockWriteGuard<'_, Replay>, PrefetchError> {
        self.0.write().map_err(|_| PrefetchError::Poisoned)
    }
}
