//! One actor: the environment, the policy it acts with (the exported graph on
//! `runtime::Policy`) and that policy's version, DrQ-v2's exploration, its own random stream and
//! the episode in progress. Every acting loop — the in-process actor, actor processes, remote
//! actors — steps one of these; what it records is what the learner's replay takes.

use crate::env::{AgentEnv, EnvError, HostObs};
use crate::episode::{Episode, EpisodeShapeError};
use crate::explore::explore_into;
use crate::rng::Rng;
use crate::schedule::Schedule;

/// How an actor explores (D3RQ.md, "Exploration").
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Exploration {
    /// σ of the Gaussian noise by agent step (DrQ-v2's `stddev_schedule`).
    pub schedule: Schedule,
    /// Agent steps of uniformly random actions before the policy acts.
    pub seed_steps: u64,
}

/// Why acting failed.
#[derive(Debug, thiserror::Error)]
pub enum ActError {
    /// The environment failed (other than a physics error, which ends the episode).
    #[error(transparent)]
    Env(#[from] EnvError),
    /// The policy failed on an observation.
    #[error("policy version {version}: {source}")]
    Policy {
        /// The version acting.
        version: u64,
        /// The runtime's error.
        source: runtime::RuntimeError,
    },
    /// A policy does not fit this actor's environment.
    #[error("policy version {version} does not fit the environment: {reason}")]
    Mismatch {
        /// The version offered.
        version: u64,
        /// What differs.
        reason: String,
    },
    /// A step did not fit the episode.
    #[error(transparent)]
    Shape(#[from] EpisodeShapeError),
}

/// What one step did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stepped {
    /// Reward summed over the action repeats.
    pub reward: f32,
    /// The episode is over (its time limit, or a physics error without a step recorded).
    pub last: bool,
}

/// One actor (see the module docs).
pub struct Actor {
    env: Box<dyn AgentEnv>,
    policy: Option<(runtime::Policy, u64)>,
    exploration: Exploration,
    rng: Rng,
    episode: Episode,
    episode_return: f64,
    /// The action of the step being taken (one buffer: a step allocates nothing).
    action: Vec<f32>,
}

impl Actor {
    /// An actor on `env` with no policy yet (it acts uniformly until it has one).
    pub fn new(env: Box<dyn AgentEnv>, exploration: Exploration, rng: Rng) -> Self {
        let episode = Episode::new(env.obs_shape(), env.action_dim());
        Actor {
            env,
            policy: None,
            exploration,
            rng,
            episode,
            episode_return: 0.0,
            action: Vec::new(),
        }
    }

    /// Acts with `policy` from now on, as `version`: it must take this environment's
    /// observation and give its action.
    pub fn set_policy(&mut self, policy: runtime::Policy, version: u64) -> Result<(), ActError> {
        let info = policy.info();
        let obs_len = self.env.obs_shape().obs_len();
        let mismatch = |reason: String| ActError::Mismatch { version, reason };
        if info.obs_len() != obs_len {
            return Err(mismatch(format!(
                "its input {:?} holds {} values, the environment's observation {obs_len}",
                info.input_shape,
                info.obs_len()
            )));
        }
        if info.action_dim != self.env.action_dim() {
            return Err(mismatch(format!(
                "it gives {} actions, the task takes {}",
                info.action_dim,
                self.env.action_dim()
            )));
        }
        self.policy = Some((policy, version));
        Ok(())
    }

    /// The version of the policy acting (None before the first).
    pub fn version(&self) -> Option<u64> {
        self.policy.as_ref().map(|(_, v)| *v)
    }

    /// Starts an episode: `Some(seed)` reseeds the task's generator, `None` continues it.
    pub fn reset(&mut self, seed: Option<u32>) -> Result<(), ActError> {
        self.env.reset(seed)?;
        self.episode.start(self.env.replay_obs())?;
        self.episode_return = 0.0;
        Ok(())
    }

    /// The policy's mean action on the current observation (None before a policy is set).
    pub fn mean(&mut self) -> Result<Option<Vec<f32>>, ActError> {
        match self.policy.as_mut() {
            Some((policy, version)) => Ok(Some(
                act_on(policy, *version, self.env.observation())?.to_vec(),
            )),
            None => Ok(None),
        }
    }

    /// One exploring step at agent step `step` (the run's count, which sets σ and the seed
    /// phase): the training action, the env step and its record in the episode.
    pub fn step(&mut self, step: u64) -> Result<Stepped, ActError> {
        let e = self.exploration;
        let action_dim = self.env.action_dim();
        // The policy's output is read in place (no copy) and the action written into the
        // actor's one buffer.
        let mean = match self.policy.as_mut() {
            Some((policy, version)) if step >= e.seed_steps => {
                Some(act_on(policy, *version, self.env.observation())?)
            }
            _ => None,
        };
        explore_into(
            mean,
            action_dim,
            step,
            e.seed_steps,
            e.schedule.value(step),
            &mut self.rng,
            &mut self.action,
        );
        let action = &self.action;
        match self.env.step(action) {
            Ok(out) => {
                self.episode
                    .push(action, out.reward, out.discount, self.env.replay_obs())?;
                self.episode_return += f64::from(out.reward);
                Ok(Stepped {
                    reward: out.reward,
                    last: out.last,
                })
            }
            // dm_control's PhysicsError: the episode ends without the step, as its time
            // limit would; the next reset recovers.
            Err(e) if e.is_physics() => Ok(Stepped {
                reward: 0.0,
                last: true,
            }),
            Err(e) => Err(e.into()),
        }
    }

    /// The episode in progress (or just finished).
    pub fn episode(&self) -> &Episode {
        &self.episode
    }

    /// Its return so far.
    pub fn episode_return(&self) -> f64 {
        self.episode_return
    }

    /// The environment (for pictures, shapes).
    pub fn env_mut(&mut self) -> &mut dyn AgentEnv {
        self.env.as_mut()
    }

    /// The random stream (checkpointed by the trainer).
    pub fn rng(&self) -> &Rng {
        &self.rng
    }
}

/// `policy`'s action on `obs`, read in place; its error names `version`.
fn act_on<'p>(
    policy: &'p mut runtime::Policy,
    version: u64,
    obs: HostObs<'_>,
) -> Result<&'p [f32], ActError> {
    let out = match obs {
        HostObs::Pixels(p) => policy.act(p),
        HostObs::State(s) => policy.act(s),
    };
    out.map_err(|source| ActError::Policy { version, source })
}
