//! What a remote actor needs to know of a run, published by the learner in the run's
//! description: the environment to build and the exploration to act with. An actor machine
//! has no trainer (no libtorch, no config parser), so this is the whole contract; the config
//! TOML published beside it is for people reading the broker.

use acting::env::{EnvSpec, ObsKind};
use acting::schedule::Schedule;
use acting::Exploration;
use serde::{Deserialize, Serialize};

use crate::error::WireError;

/// Remote actor `id` draws from the run's random stream `REMOTE_SEED_STREAMS + id` (local
/// actors use 0..N, evaluation `u64::MAX`), so no two actors of a run share one.
pub const REMOTE_SEED_STREAMS: u64 = 1 << 32;

/// The actors' part of a run's config.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ActorSetup {
    /// DMC task name.
    pub task: String,
    /// `pixels` or `state`.
    pub obs: String,
    /// Frames stacked into one pixel observation.
    pub frame_stack: usize,
    /// Physics steps per agent step.
    pub action_repeat: usize,
    /// DrQ-v2's exploration-noise schedule, as written in the config (`linear(1.0,0.1,500000)`).
    pub stddev_schedule: String,
    /// Agent steps of uniform random actions before the policy acts.
    pub seed_steps: u64,
    /// The run's seed (each actor takes its own stream of it).
    pub seed: u64,
}

impl ActorSetup {
    /// The setup of a run with environment `env` and exploration `exploration`.
    pub fn new(env: &EnvSpec, exploration: &Exploration, seed: u64) -> Self {
        ActorSetup {
            task: env.task.clone(),
            obs: env.obs.as_str().to_string(),
            frame_stack: env.frame_stack,
            action_repeat: env.action_repeat,
            stddev_schedule: exploration.schedule.to_string(),
            seed_steps: exploration.seed_steps,
            seed,
        }
    }

    /// As stored in the run's description.
    pub fn to_json(&self) -> String {
        // A struct of plain fields always serialises.
        serde_json::to_string(self).unwrap_or_default()
    }

    /// Reads a stored setup back, checking every field.
    pub fn from_json(text: &str) -> Result<Self, WireError> {
        let setup: ActorSetup = serde_json::from_str(text)
            .map_err(|e| WireError::Corrupt(format!("actor setup: {e}")))?;
        setup.env_spec()?;
        setup.exploration()?;
        Ok(setup)
    }

    /// The environment to build.
    pub fn env_spec(&self) -> Result<EnvSpec, WireError> {
        let obs: ObsKind = self
            .obs
            .parse()
            .map_err(|e| WireError::Corrupt(format!("actor setup: obs: {e}")))?;
        if self.frame_stack == 0 || self.action_repeat == 0 {
            return Err(WireError::Corrupt(format!(
                "actor setup: frame_stack {} and action_repeat {} must be at least 1",
                self.frame_stack, self.action_repeat
            )));
        }
        Ok(EnvSpec {
            task: self.task.clone(),
            obs,
            frame_stack: self.frame_stack,
            action_repeat: self.action_repeat,
        })
    }

    /// The exploration to act with.
    pub fn exploration(&self) -> Result<Exploration, WireError> {
        let schedule: Schedule = self
            .stddev_schedule
            .parse()
            .map_err(|e| WireError::Corrupt(format!("actor setup: {e}")))?;
        Ok(Exploration {
            schedule,
            seed_steps: self.seed_steps,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_setup_reads_back_and_a_bad_one_is_named() {
        let env = EnvSpec {
            task: "cartpole_swingup".into(),
            obs: ObsKind::Pixels,
            frame_stack: 3,
            action_repeat: 2,
        };
        let exploration = Exploration {
            schedule: "linear(1.0,0.1,100000)".parse().unwrap(),
            seed_steps: 2000,
        };
        let setup = ActorSetup::new(&env, &exploration, 4);
        let back = ActorSetup::from_json(&setup.to_json()).unwrap();
        assert_eq!(back, setup);
        assert_eq!(back.env_spec().unwrap(), env);
        assert_eq!(back.exploration().unwrap().schedule, exploration.schedule);
        let bad = setup.to_json().replace("pixels", "voxels");
        let e = ActorSetup::from_json(&bad).unwrap_err().to_string();
        assert!(e.contains("obs"), "{e}");
        let bad = setup.to_json().replace("linear", "lineal");
        assert!(ActorSetup::from_json(&bad).is_err());
    }
}
