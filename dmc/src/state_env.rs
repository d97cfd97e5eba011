//! [`StateEnv`]: a task with flattened `f32` observations, agent actions in [-1, 1] and
//! action repeat — the state-based counterpart of [`crate::PixelEnv`].

use std::path::Path;

use crate::action::ActionScale;
use crate::env::Env;
use crate::error::Result;
use crate::task::TaskDef;

/// What one agent step returns.
#[derive(Debug, Clone, Copy)]
pub struct AgentStep<'a, T> {
    /// The observation after the step.
    pub observation: &'a [T],
    /// Sum over the repeated control steps of reward × running discount (DrQ-v2's
    /// ActionRepeatWrapper); 0 at reset.
    pub reward: f64,
    /// Product of the repeats' discounts; 1 at reset.
    pub discount: f64,
    /// Whether the episode ended (time limit).
    pub last: bool,
}

/// Runs one agent step: `repeat` control steps of the same action, summing rewards.
pub(crate) fn repeat_step(
    env: &mut Env,
    action: &[f64],
    repeat: usize,
) -> Result<(f64, f64, bool)> {
    let (mut reward, mut discount) = (0.0, 1.0);
    for _ in 0..repeat {
        let ts = env.step(action)?;
        reward += ts.reward.unwrap_or(0.0) * discount;
        discount *= ts.discount.unwrap_or(1.0);
        if ts.last() {
            return Ok((reward, discount, true));
        }
    }
    Ok((reward, discount, false))
}

/// A task with flattened `f32` state observations.
pub struct StateEnv {
    env: Env,
    scale: ActionScale,
    action_repeat: usize,
    action: Vec<f64>,
    observation: Vec<f32>,
}

impl StateEnv {
    /// The task `def` with models from `xml_dir`, repeating each action `action_repeat` times.
    pub fn new(def: &'static TaskDef, xml_dir: &Path, action_repeat: usize) -> Result<StateEnv> {
        let env = Env::new(def, xml_dir)?;
        let scale = ActionScale::new(env.action_spec());
        Ok(StateEnv {
            action: vec![0.0; scale.len()],
            observation: vec![0.0; env.observation_spec().len],
            scale,
            action_repeat: action_repeat.max(1),
            env,
        })
    }

    /// Starts an episode (see [`Env::reset`] for the seed semantics).
    pub fn reset(&mut self, seed: Option<u32>) -> Result<AgentStep<'_, f32>> {
        self.env.reset(seed)?;
        self.copy_observation();
        Ok(AgentStep {
            observation: &self.observation,
            reward: 0.0,
            discount: 1.0,
            last: false,
        })
    }

    /// One agent step with `action` in [-1, 1].
    pub fn step(&mut self, action: &[f32]) -> Result<AgentStep<'_, f32>> {
        self.scale
            .apply(&self.env.name(), action, &mut self.action)?;
        let (reward, discount, last) =
            repeat_step(&mut self.env, &self.action, self.action_repeat)?;
        self.copy_observation();
        Ok(AgentStep {
            observation: &self.observation,
            reward,
            discount,
            last,
        })
    }

    fn copy_observation(&mut self) {
        for (o, &x) in self.observation.iter_mut().zip(self.env.observation()) {
            *o = x as f32;
        }
    }

    /// Length of the observation vector.
    pub fn observation_len(&self) -> usize {
        self.observation.len()
    }

    /// Number of action dimensions.
    pub fn action_len(&self) -> usize {
        self.scale.len()
    }

    /// Control steps per agent step.
    pub fn action_repeat(&self) -> usize {
        self.action_repeat
    }

    /// The wrapped environment.
    pub fn env(&self) -> &Env {
        &self.env
    }

    /// The wrapped environment, mutable.
    pub fn env_mut(&mut self) -> &mut Env {
        &mut self.env
    }
}
