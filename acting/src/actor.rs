//! One actor: the environment, the policy it acts with (the exported graph on
//! `runtime::Policy`) and that policy's version, DrQ-v2's exploration, its own random stream and
//! the episode in progress. Every acting loop steps one of these — actor threads, actor
//! processes and remote actors with their own runtime policy ([`Actor::step`]), the 1-actor
//! loop around the learner's libtorch policy, which changes every other step
//! ([`Actor::act_around`], then [`Actor::take_action`]); what it records is what the learner's
//! replay takes.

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
#[derive(Debug, Clone, PartialEq)]
pub struct Stepped {
    /// Reward summed over the action repeats.
    pub reward: f32,
    /// The episode is over (its time limit, or a physics error without a step recorded).
    pub last: bool,
    /// The physics error that ended the episode without this step (dm_control's
    /// `PhysicsError`), if one did.
    pub physics_error: Option<String>,
}

/// One actor (see the module docs).
pub struct Actor {
    env: Box<dyn AgentEnv>,
    policy: Option<(runtime::Policy, u64)>,
    explorer: Explorer,
    episode: Episode,
    episode_return: f64,
}

/// The exploration, its random stream and the action of the step being taken (one buffer: a
/// step allocates nothing).
struct Explorer {
    exploration: Exploration,
    rng: Rng,
    action: Vec<f32>,
}

impl Explorer {
    /// The training action at `step` around `mean` (uniform without one or in the seed phase).
    fn explore(&mut self, mean: Option<&[f32]>, action_dim: usize, step: u64) -> &[f32] {
        let e = &self.exploration;
        let std = e.schedule.value(step);
        let (rng, action) = (&mut self.rng, &mut self.action);
        explore_into(mean, action_dim, step, e.seed_steps, std, rng, action);
        action
    }
}

impl Actor {
    /// An actor on `env` with no policy yet (it acts uniformly until it has one).
    pub fn new(env: Box<dyn AgentEnv>, exploration: Exploration, rng: Rng) -> Self {
        let episode = Episode::new(env.obs_shape(), env.action_dim());
        Actor {
            env,
            policy: None,
            explorer: Explorer {
                exploration,
                rng,
                action: Vec::new(),
            },
            episode,
            episode_return: 0.0,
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

    /// The current observation (what a policy held elsewhere acts on: [`Actor::act_around`]).
    pub fn observation(&self) -> HostObs<'_> {
        self.env.observation()
    }

    /// Chooses the training action at agent step `step` (the run's count, which sets σ and the
    /// seed phase) around this actor's own policy; [`Actor::take_action`] then takes it.
    pub fn act(&mut self, step: u64) -> Result<&[f32], ActError> {
        // The policy's output is read in place (no copy) and the action written into the
        // actor's one buffer.
        let mean = match self.policy.as_mut() {
            Some((policy, version)) if step >= self.explorer.exploration.seed_steps => {
                Some(act_on(policy, *version, self.env.observation())?)
            }
            _ => None,
        };
        Ok(self.explorer.explore(mean, self.env.action_dim(), step))
    }

    /// Chooses the training action at agent step `step` around `mean`, the mean action of a
    /// policy the caller holds on [`Actor::observation`] (the 1-actor loop's libtorch policy,
    /// which the learner updates between steps); None acts uniformly, as the seed phase does.
    pub fn act_around(&mut self, step: u64, mean: Option<&[f32]>) -> &[f32] {
        self.explorer.explore(mean, self.env.action_dim(), step)
    }

    /// Takes the action chosen last in the environment and records the step in the episode.
    pub fn take_action(&mut self) -> Result<Stepped, ActError> {
        let action = &self.explorer.action;
        match self.env.step(action) {
            Ok(out) => {
                self.episode
                    .push(action, out.reward, out.discount, self.env.replay_obs())?;
                self.episode_return += f64::from(out.reward);
                Ok(Stepped {
                    reward: out.reward,
                    last: out.last,
                    physics_error: None,
                })
            }
            // dm_control's PhysicsError: the episode ends without the step, as its time
            // limit would; the next reset recovers.
            Err(e) if e.is_physics() => Ok(Stepped {
                reward: 0.0,
                last: true,
                physics_error: Some(e.to_string()),
            }),
            Err(e) => Err(e.into()),
        }
    }

    /// One exploring step at agent step `step`: [`Actor::act`], then [`Actor::take_action`].
    pub fn step(&mut self, step: u64) -> Result<Stepped, ActError> {
        self.act(step)?;
        self.take_action()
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
        &self.explorer.rng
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
