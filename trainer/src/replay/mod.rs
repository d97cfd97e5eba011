//! The replay buffer: a ring of time steps holding each rendered frame once (u8, channels-first),
//! with frame stacks rebuilt by index at sampling time and n-step windows kept inside one episode.
//!
//! Slot layout: an episode of `L` steps takes `L + 1` consecutive slots (mod capacity), one per
//! observation; slot `k` also holds the action, reward and discount of the step that led to it
//! (zeros for the reset slot). A transition starts at any slot whose episode still holds the
//! `frame_stack − 1` observations before it and the `n` after it.

mod persist;
mod prefetch;
mod sample;
mod shared;

pub use acting::episode::{Episode, EpisodeShapeError, ObsRef};
pub use persist::REPLAY_FILE;
pub use prefetch::{PrefetchError, Prefetcher, Prepared};
pub use sample::{BatchObs, HostBatch, SampleError};
pub use shared::SharedReplay;

use crate::obs_shape::{ObsShape, FRAME_CHANNELS};

/// Marks a slot that was never written.
const EMPTY: u64 = u64::MAX;

/// The replay storage.
#[derive(Debug)]
pub struct Replay {
    layout: ObsShape,
    action_dim: usize,
    capacity: usize,
    nstep: usize,
    discount: f32,
    frames: Vec<u8>,
    states: Vec<f32>,
    actions: Vec<f32>,
    rewards: Vec<f32>,
    discounts: Vec<f32>,
    /// Serial number of the episode that wrote each slot (`EMPTY` if none).
    episode_of: Vec<u64>,
    /// Index of the slot's observation within its episode.
    step_of: Vec<u32>,
    head: usize,
    written: usize,
    episodes_added: u64,
    steps_added: u64,
}

/// Errors of adding to the replay.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The episode does not fit.
    #[error(
        "episode of {steps} steps does not fit a replay of capacity {capacity}; raise \
         replay_capacity (--set replay_capacity=N)"
    )]
    EpisodeTooLong {
        /// Steps of the episode.
        steps: usize,
        /// Replay capacity in slots.
        capacity: usize,
    },
    /// An episode built for another layout.
    #[error("episode has {got} observation values per step, the replay stores {expected}")]
    Layout {
        /// Values per observation in the episode.
        got: usize,
        /// Values per observation in the replay.
        expected: usize,
    },
}

impl Replay {
    /// An empty replay of `capacity` slots. Memory is reserved lazily by the OS (the zeroed
    /// allocation is only committed as slots are written), so `bytes()` is the ceiling.
    pub fn new(
        layout: ObsShape,
        action_dim: usize,
        capacity: usize,
        nstep: usize,
        discount: f32,
    ) -> Self {
        let (frames, states) = match layout {
            ObsShape::Pixels { .. } => (vec![0u8; capacity * layout.frame_len()], Vec::new()),
            ObsShape::State { dim } => (Vec::new(), vec![0f32; capacity * dim]),
        };
        Self {
            layout,
            action_dim,
            capacity,
            nstep,
            discount,
            frames,
            states,
            actions: vec![0.0; capacity * action_dim],
            rewards: vec![0.0; capacity],
            discounts: vec![0.0; capacity],
            episode_of: vec![EMPTY; capacity],
            step_of: vec![0; capacity],
            head: 0,
            written: 0,
            episodes_added: 0,
            steps_added: 0,
        }
    }

    /// Bytes of one slot: one frame (or state) plus action, reward, discount and bookkeeping.
    pub fn bytes_per_slot(layout: ObsShape, action_dim: usize) -> usize {
        let obs = match layout {
            ObsShape::Pixels { .. } => layout.frame_len(),
            ObsShape::State { dim } => 4 * dim,
        };
        obs + 4 * action_dim + 4 + 4 + 8 + 4
    }

    /// Bytes the full replay occupies.
    pub fn bytes(&self) -> usize {
        self.capacity * Self::bytes_per_slot(self.layout, self.action_dim)
    }

    /// Observation layout.
    pub fn layout(&self) -> ObsShape {
        self.layout
    }

    /// Action dimension.
    pub fn action_dim(&self) -> usize {
        self.action_dim
    }

    /// Capacity in slots (≈ transitions).
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// The n of the n-step returns.
    pub fn nstep(&self) -> usize {
        self.nstep
    }

    /// Slots written so far (at most the capacity).
    pub fn len(&self) -> usize {
        self.written
    }

    /// True before the first episode.
    pub fn is_empty(&self) -> bool {
        self.written == 0
    }

    /// Episodes added since creation.
    pub fn episodes_added(&self) -> u64 {
        self.episodes_added
    }

    /// Steps (transitions) added since creation.
    pub fn steps_added(&self) -> u64 {
        self.steps_added
    }

    /// Appends a finished (or truncated) episode, overwriting the oldest slots when full.
    pub fn add_episode(&mut self, episode: &Episode) -> Result<(), ReplayError> {
        let n_obs = episode.observations();
        if n_obs == 0 {
            return Ok(());
        }
        if n_obs > self.capacity {
            return Err(ReplayError::EpisodeTooLong {
                steps: episode.len(),
                capacity: self.capacity,
            });
        }
        let per = self.layout.frame_len();
        let stored = match self.layout {
            ObsShape::Pixels { .. } => episode.frames().len(),
            ObsShape::State { .. } => episode.states().len(),
        };
        if stored != n_obs * per {
            return Err(ReplayError::Layout {
                got: stored / n_obs,
                expected: per,
            });
        }
        let id = self.episodes_added;
        let a = self.action_dim;
        for k in 0..n_obs {
            let slot = self.head;
            match self.layout {
                ObsShape::Pixels { .. } => self.frames[slot * per..(slot + 1) * per]
                    .copy_from_slice(&episode.frames()[k * per..(k + 1) * per]),
                ObsShape::State { .. } => self.states[slot * per..(slot + 1) * per]
                    .copy_from_slice(&episode.states()[k * per..(k + 1) * per]),
            }
            let dst = &mut self.actions[slot * a..(slot + 1) * a];
            if k == 0 {
                dst.fill(0.0);
                self.rewards[slot] = 0.0;
                self.discounts[slot] = 1.0;
            } else {
                dst.copy_from_slice(&episode.actions()[(k - 1) * a..k * a]);
                self.rewards[slot] = episode.rewards()[k - 1];
                self.discounts[slot] = episode.discounts()[k - 1];
            }
            self.episode_of[slot] = id;
            self.step_of[slot] = k as u32;
            self.head = (self.head + 1) % self.capacity;
            self.written = (self.written + 1).min(self.capacity);
        }
        self.episodes_added += 1;
        self.steps_added += episode.len() as u64;
        Ok(())
    }

    fn offset(&self, slot: usize, delta: isize) -> usize {
        (slot as isize + delta).rem_euclid(self.capacity as isize) as usize
    }

    /// Whether a transition can start at `slot`: its episode still holds the stack history
    /// before it and the n steps after it.
    pub fn is_valid_start(&self, slot: usize) -> bool {
        let id = self.episode_of[slot];
        if id == EMPTY {
            return false;
        }
        let t = self.step_of[slot] as usize;
        let end = self.offset(slot, self.nstep as isize);
        if self.episode_of[end] != id || self.step_of[end] as usize != t + self.nstep {
            return false;
        }
        let back = t.min(self.layout.history());
        let first = self.offset(slot, -(back as isize));
        // The ring overwrites in slot order, so if the oldest needed slot is intact so is
        // everything after it.
        self.episode_of[first] == id && self.step_of[first] as usize == t - back
    }

    /// Transitions that can be sampled now (counts every slot; for tests and reports).
    pub fn count_valid(&self) -> usize {
        (0..self.written)
            .filter(|&s| self.is_valid_start(s))
            .count()
    }
}

#[cfg(test)]
mod tests;
