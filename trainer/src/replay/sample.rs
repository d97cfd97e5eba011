//! Drawing a batch: uniform over valid transitions, stacks rebuilt from single frames, n-step
//! return and discount summed as DrQ-v2 sums them, and the random shift applied on the way.

use super::{Replay, FRAME_CHANNELS};
use crate::augment::{shift_into, Shift, SHIFTS};
use crate::obs_shape::ObsShape;
use crate::rng::Rng;

/// Observations of a batch, row-major `[B, ...]`.
#[derive(Debug, Clone, PartialEq)]
pub enum BatchObs {
    /// `u8[B, stack·3, H, W]`.
    Pixels(Vec<u8>),
    /// `f32[B, S]`.
    State(Vec<f32>),
}

/// A batch on the host, ready to become tensors.
#[derive(Debug, Clone, PartialEq)]
pub struct HostBatch {
    /// Number of transitions.
    pub size: usize,
    /// Observation layout.
    pub layout: ObsShape,
    /// Action dimension.
    pub action_dim: usize,
    /// x_t (augmented when pixels).
    pub obs: BatchObs,
    /// a_t, `f32[B, A]`.
    pub action: Vec<f32>,
    /// R = Σ_{i<n} (Π_{j<i} γ d_{t+j}) r_{t+i}, `f32[B]`.
    pub reward: Vec<f32>,
    /// γ_n = Π_{i<n} γ d_{t+i}, `f32[B]`.
    pub discount: Vec<f32>,
    /// x_{t+n} (augmented independently when pixels).
    pub next_obs: BatchObs,
    /// ε for the target policy's action, standard normal `f32[B, A]`.
    pub target_noise: Vec<f32>,
    /// ε for the actor update's action, standard normal `f32[B, A]`.
    pub actor_noise: Vec<f32>,
}

/// Why no batch could be drawn.
#[derive(Debug, thiserror::Error)]
pub enum SampleError {
    /// Nothing valid to sample yet.
    #[error(
        "the replay holds no complete n-step transition yet ({slots} slots written, n = {nstep})"
    )]
    Empty {
        /// Slots written.
        slots: usize,
        /// n of the n-step return.
        nstep: usize,
    },
}

/// Draws until this many invalid slots in a row before concluding the replay is empty. Invalid
/// slots are the last n of each episode and a few at the write head: a small fraction.
const MAX_REJECTIONS: usize = 10_000;

impl Replay {
    /// A uniformly random valid transition start.
    pub fn sample_start(&self, rng: &mut Rng) -> Result<usize, SampleError> {
        if self.written > 0 {
            for _ in 0..MAX_REJECTIONS {
                let slot = rng.below(self.written as u64) as usize;
                if self.is_valid_start(slot) {
                    return Ok(slot);
                }
            }
        }
        Err(SampleError::Empty {
            slots: self.written,
            nstep: self.nstep,
        })
    }

    /// Writes the observation at `slot` into `dst` (`obs_len` values), the stack shifted by
    /// `shift` (pixels) or the state copied.
    fn write_obs_u8(&self, slot: usize, shift: Shift, dst: &mut [u8]) {
        if let ObsShape::Pixels {
            stack,
            height,
            width,
        } = self.layout
        {
            let per = self.layout.frame_len();
            let t = self.step_of[slot] as usize;
            for k in 0..stack {
                // Oldest first; before the episode's start the reset frame repeats.
                let back = (stack - 1 - k).min(t);
                let src_slot = self.offset(slot, -(back as isize));
                let src = &self.frames[src_slot * per..(src_slot + 1) * per];
                shift_into(
                    src,
                    &mut dst[k * per..(k + 1) * per],
                    FRAME_CHANNELS,
                    height,
                    width,
                    shift,
                );
            }
        }
    }

    /// The n-step return and discount of the transition starting at `slot`.
    pub fn nstep_return(&self, slot: usize) -> (f32, f32) {
        let mut reward = 0.0f32;
        let mut discount = 1.0f32;
        for i in 1..=self.nstep {
            let s = self.offset(slot, i as isize);
            reward += discount * self.rewards[s];
            discount *= self.discounts[s] * self.discount;
        }
        (reward, discount)
    }

    /// Draws `size` transitions. `augment` applies DrQ's random shift to pixel observations
    /// (independently for x_t and x_{t+n}).
    pub fn sample(
        &self,
        size: usize,
        augment: bool,
        rng: &mut Rng,
    ) -> Result<HostBatch, SampleError> {
        let a = self.action_dim;
        let obs_len = self.layout.obs_len();
        let mut action = vec![0f32; size * a];
        let mut reward = vec![0f32; size];
        let mut discount = vec![0f32; size];
        let mut starts = Vec::with_capacity(size);
        for b in 0..size {
            let slot = self.sample_start(rng)?;
            let first_action = self.offset(slot, 1);
            action[b * a..(b + 1) * a]
                .copy_from_slice(&self.actions[first_action * a..(first_action + 1) * a]);
            (reward[b], discount[b]) = self.nstep_return(slot);
            starts.push((slot, self.offset(slot, self.nstep as isize)));
        }
        let (obs, next_obs) = match self.layout {
            ObsShape::Pixels { .. } => {
                let mut o = vec![0u8; size * obs_len];
                let mut n = vec![0u8; size * obs_len];
                let draw_shift = |rng: &mut Rng| {
                    if augment {
                        Shift {
                            dx: rng.below(SHIFTS as u64) as usize,
                            dy: rng.below(SHIFTS as u64) as usize,
                        }
                    } else {
                        Shift::NONE
                    }
                };
                for (b, &(slot, next)) in starts.iter().enumerate() {
                    let s0 = draw_shift(rng);
                    let s1 = draw_shift(rng);
                    self.write_obs_u8(slot, s0, &mut o[b * obs_len..(b + 1) * obs_len]);
                    self.write_obs_u8(next, s1, &mut n[b * obs_len..(b + 1) * obs_len]);
                }
                (BatchObs::Pixels(o), BatchObs::Pixels(n))
            }
            ObsShape::State { .. } => {
                let mut o = vec![0f32; size * obs_len];
                let mut n = vec![0f32; size * obs_len];
                for (b, &(slot, next)) in starts.iter().enumerate() {
                    o[b * obs_len..(b + 1) * obs_len]
                        .copy_from_slice(&self.states[slot * obs_len..(slot + 1) * obs_len]);
                    n[b * obs_len..(b + 1) * obs_len]
                        .copy_from_slice(&self.states[next * obs_len..(next + 1) * obs_len]);
                }
                (BatchObs::State(o), BatchObs::State(n))
            }
        };
        let mut target_noise = vec![0f32; size * a];
        let mut actor_noise = vec![0f32; size * a];
        rng.fill_normal(&mut target_noise);
        rng.fill_normal(&mut actor_noise);
        Ok(HostBatch {
            size,
            layout: self.layout,
            action_dim: a,
            obs,
            action,
            reward,
            discount,
            next_obs,
            target_noise,
            actor_noise,
        })
    }
}
