//! The agent-facing action convention: every task takes actions in [-1, 1], mapped
//! linearly onto the task's own bounds as dm_control's `action_scale.Wrapper` does
//! (DrQ-v2 wraps every environment this way; only quadruped's bounds differ from
//! [-1, 1]).

use crate::env::ActionSpec;
use crate::error::{Error, Result};

/// Maps agent actions in [-1, 1] to the task's bounds.
#[derive(Debug, Clone)]
pub struct ActionScale {
    minimum: Vec<f64>,
    scale: Vec<f64>,
}

impl ActionScale {
    /// The scaling for `spec`.
    pub fn new(spec: &ActionSpec) -> ActionScale {
        // action_scale.Wrapper: orig_min + (orig_max - orig_min) / (1 - (-1)) * (a - (-1)).
        let scale = spec
            .minimum
            .iter()
            .zip(&spec.maximum)
            .map(|(lo, hi)| (hi - lo) / 2.0)
            .collect();
        ActionScale {
            minimum: spec.minimum.clone(),
            scale,
        }
    }

    /// Number of action dimensions.
    pub fn len(&self) -> usize {
        self.minimum.len()
    }

    /// Whether there are no action dimensions.
    pub fn is_empty(&self) -> bool {
        self.minimum.is_empty()
    }

    /// Writes the task action for `agent` (in [-1, 1]) into `out`. Refuses a wrong length
    /// or a non-finite value, naming the task.
    pub fn apply(&self, task: &str, agent: &[f32], out: &mut [f64]) -> Result<()> {
        if agent.len() != self.len() {
            return Err(Error::BadAction {
                task: task.into(),
                reason: format!(
                    "{} values given, the task has {} actuators",
                    agent.len(),
                    self.len()
                ),
            });
        }
        for (i, (&a, o)) in agent.iter().zip(out.iter_mut()).enumerate() {
            if !a.is_finite() {
                return Err(Error::BadAction {
                    task: task.into(),
                    reason: format!("action[{i}] is {a}; actions must be finite"),
                });
            }
            *o = self.minimum[i] + self.scale[i] * (a as f64 + 1.0);
        }
        Ok(())
    }
}
