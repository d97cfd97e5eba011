//! One episode as an actor records it, committed to the replay whole when it ends (as DrQ-v2's
//! replay storage does), so that concurrent actors never interleave their steps.

use crate::obs_shape::ObsShape;

/// The steps of one episode: `len() + 1` observations (the reset one first) and, for each step,
/// the action taken, the reward and the discount that followed.
#[derive(Debug, Clone)]
pub struct Episode {
    layout: ObsShape,
    action_dim: usize,
    /// Newest frame (pixels, `u8[3·H·W]`) per observation.
    frames: Vec<u8>,
    /// State vector per observation.
    states: Vec<f32>,
    /// `action_dim` values per step.
    actions: Vec<f32>,
    rewards: Vec<f32>,
    discounts: Vec<f32>,
    observations: usize,
}

/// A step was pushed with data of the wrong size.
#[derive(Debug, thiserror::Error)]
#[error("episode step: {what} has {got} values, the replay expects {expected}")]
pub struct EpisodeShapeError {
    what: &'static str,
    got: usize,
    expected: usize,
}

impl Episode {
    /// An empty episode for observations of `layout` and actions of `action_dim`.
    pub fn new(layout: ObsShape, action_dim: usize) -> Self {
        Self {
            layout,
            action_dim,
            frames: Vec::new(),
            states: Vec::new(),
            actions: Vec::new(),
            rewards: Vec::new(),
            discounts: Vec::new(),
            observations: 0,
        }
    }

    /// Number of steps (transitions) recorded.
    pub fn len(&self) -> usize {
        self.rewards.len()
    }

    /// True before the first step.
    pub fn is_empty(&self) -> bool {
        self.rewards.is_empty()
    }

    /// The newest frame of each observation, concatenated (pixel episodes).
    pub fn frames(&self) -> &[u8] {
        &self.frames
    }

    /// The state of each observation, concatenated (state episodes).
    pub fn states(&self) -> &[f32] {
        &self.states
    }

    /// The actions taken, `action_dim` per step.
    pub fn actions(&self) -> &[f32] {
        &self.actions
    }

    /// The reward of each step.
    pub fn rewards(&self) -> &[f32] {
        &self.rewards
    }

    /// The discount after each step (0 where the episode ended in a terminal state).
    pub fn discounts(&self) -> &[f32] {
        &self.discounts
    }

    /// Number of observations recorded (steps + 1 once started).
    pub fn observations(&self) -> usize {
        self.observations
    }

    /// Forgets everything, keeping the allocations.
    pub fn clear(&mut self) {
        self.frames.clear();
        self.states.clear();
        self.actions.clear();
        self.rewards.clear();
        self.discounts.clear();
        self.observations = 0;
    }

    fn push_observation(&mut self, obs: ObsRef<'_>) -> Result<(), EpisodeShapeError> {
        match (self.layout, obs) {
            (ObsShape::Pixels { .. }, ObsRef::Frame(frame)) => {
                let expected = self.layout.frame_len();
                if frame.len() != expected {
                    return Err(EpisodeShapeError {
                        what: "frame",
                        got: frame.len(),
                        expected,
                    });
                }
                self.frames.extend_from_slice(frame);
            }
            (ObsShape::State { dim }, ObsRef::State(state)) => {
                if state.len() != dim {
                    return Err(EpisodeShapeError {
                        what: "state",
                        got: state.len(),
                        expected: dim,
                    });
                }
                self.states.extend_from_slice(state);
            }
            (ObsShape::Pixels { .. }, ObsRef::State(s)) => {
                return Err(EpisodeShapeError {
                    what: "state observation for a pixel replay",
                    got: s.len(),
                    expected: 0,
                })
            }
            (ObsShape::State { dim }, ObsRef::Frame(f)) => {
                return Err(EpisodeShapeError {
                    what: "frame for a state replay",
                    got: f.len(),
                    expected: dim,
                })
            }
        }
        self.observations += 1;
        Ok(())
    }

    /// Starts the episode with the reset observation (clearing any previous content).
    pub fn start(&mut self, obs: ObsRef<'_>) -> Result<(), EpisodeShapeError> {
        self.clear();
        self.push_observation(obs)
    }

    /// Records one step: the action taken, the reward and discount received and the
    /// observation that followed.
    pub fn push(
        &mut self,
        action: &[f32],
        reward: f32,
        discount: f32,
        next_obs: ObsRef<'_>,
    ) -> Result<(), EpisodeShapeError> {
        if action.len() != self.action_dim {
            return Err(EpisodeShapeError {
                what: "action",
                got: action.len(),
                expected: self.action_dim,
            });
        }
        if self.observations == 0 {
            return Err(EpisodeShapeError {
                what: "observations before the first step (call start first)",
                got: 0,
                expected: 1,
            });
        }
        self.push_observation(next_obs)?;
        self.actions.extend_from_slice(action);
        self.rewards.push(reward);
        self.discounts.push(discount);
        Ok(())
    }
}

/// A borrowed observation as the replay stores it: the newest frame, or the state vector.
#[derive(Debug, Clone, Copy)]
pub enum ObsRef<'a> {
    /// The newest RGB frame, `u8[3·H·W]` channels-first.
    Frame(&'a [u8]),
    /// The state vector.
    State(&'a [f32]),
}
