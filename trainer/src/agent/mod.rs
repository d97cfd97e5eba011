//! The D3rQ agent (D3RQ.md, "Critic update", "Actor update"): policy, double critic, EMA target
//! critic, three Adams, and one update step. `CriticKind::Scalar` is DrQ-v2's critic in the
//! same code.

mod batch;
mod policy;
mod spec;
mod work;

pub use batch::Batch;
pub use policy::{HostObs, HostWeights, Policy};
pub use spec::AgentSpec;
pub use work::{update_work, UpdateWork};

use tch::nn::VarStore;
use tch::{Device, Kind, TchError, Tensor};

use crate::config::CriticKind;
use crate::distributional::{actor_loss, critic_loss, expectation, lower_mean_head};
use crate::nets::Critic;
use crate::optim::{Adam, AdamStateError};
use policy::named;

/// The phases of [`Agent::update`] in order, as [`Agent::update_marked`] reports them.
pub const UPDATE_PHASES: [&str; 11] = [
    "encoder forward (obs, with grad)",
    "encoder forward (next obs, no grad)",
    "target: actor + target critic + C51 projection / TD target",
    "critic forward + loss",
    "backward: critic loss → critic + encoder",
    "Adam: encoder",
    "Adam: critic",
    "actor forward + critic Q + actor loss",
    "backward: actor loss → actor",
    "Adam: actor",
    "EMA of the target critic",
];

/// Scalar results of one update, kept as tensors so reading them (a device sync) is optional.
#[derive(Debug)]
pub struct UpdateStats {
    /// Critic loss (Σ_k cross-entropy, or Σ_k squared error), batch mean.
    pub critic_loss: Tensor,
    /// Actor loss −mean_b min_k Q_k.
    pub actor_loss: Tensor,
    /// Mean over heads and batch of Q(x_t, a_t) (the expectation for distributions).
    pub q_mean: Tensor,
    /// Mean of the target value R + γ_n V(x_{t+n}).
    pub target_mean: Tensor,
}

/// The same numbers read to the host.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct UpdateValues {
    /// See [`UpdateStats::critic_loss`].
    pub critic_loss: f64,
    /// See [`UpdateStats::actor_loss`].
    pub actor_loss: f64,
    /// See [`UpdateStats::q_mean`].
    pub q_mean: f64,
    /// See [`UpdateStats::target_mean`].
    pub target_mean: f64,
}

impl UpdateStats {
    /// Reads the values (synchronises with the device).
    pub fn values(&self) -> Result<UpdateValues, TchError> {
        Ok(UpdateValues {
            critic_loss: self.critic_loss.f_double_value(&[])?,
            actor_loss: self.actor_loss.f_double_value(&[])?,
            q_mean: self.q_mean.f_double_value(&[])?,
            target_mean: self.target_mean.f_double_value(&[])?,
        })
    }
}

/// Why an agent state could not be restored.
#[derive(Debug, thiserror::Error)]
pub enum AgentStateError {
    /// A weight is absent.
    #[error(
        "checkpoint lacks weight `{0}` (was it written for another task, obs mode or critic?)"
    )]
    Missing(String),
    /// A weight has another shape.
    #[error("checkpoint weight `{name}` has shape {got:?}, this agent {expected:?} (was it written with other dims?)")]
    Shape {
        /// Tensor name.
        name: String,
        /// Stored shape.
        got: Vec<i64>,
        /// Expected shape.
        expected: Vec<i64>,
    },
    /// An optimiser state did not fit.
    #[error(transparent)]
    Optimiser(#[from] AdamStateError),
    /// libtorch failed.
    #[error("restoring `{0}`: {1}")]
    Torch(String, TchError),
}

/// The learner's agent.
#[derive(Debug)]
pub struct Agent {
    /// Encoder and actor.
    pub policy: Policy,
    critic_vs: VarStore,
    critic: Critic,
    target_vs: VarStore,
    target: Critic,
    encoder_opt: Option<Adam>,
    actor_opt: Adam,
    critic_opt: Adam,
    atoms: Tensor,
    updates: u64,
}

/// a = clamp(μ + clip(σ ε, −c, c), −1, 1) with DrQ-v2's straight-through clamp (the gradient
/// passes the final clamp as identity, as its `TruncatedNormal._clamp` does).
fn noisy_action(mu: &Tensor, noise: &Tensor, std: f64, clip: f64) -> Tensor {
    let x = mu + (noise * std).clamp(-clip, clip);
    let clamped = x.detach().clamp(-1.0, 1.0);
    &x - x.detach() + clamped
}

fn sorted_params(vs: &VarStore) -> Vec<(String, Tensor)> {
    named(vs, "p")
        .into_iter()
        .map(|(k, t)| (k.trim_start_matches("p.").to_string(), t))
        .collect()
}

impl Agent {
    /// A freshly initialised agent on `device` (weights from libtorch's RNG: call
    /// `tch::manual_seed` first for a reproducible init).
    pub fn new(spec: AgentSpec, device: Device) -> Self {
        let policy = Policy::new(spec, device);
        let repr = policy.repr_dim();
        let build = |vs: &VarStore| {
            Critic::new(
                &vs.root(),
                repr,
                spec.action_dim,
                spec.feature_dim,
                spec.hidden_dim,
                spec.critic_outputs(),
                spec.mlp_precision.kind(),
            )
        };
        let critic_vs = VarStore::new(device);
        let critic = build(&critic_vs);
        let mut target_vs = VarStore::new(device);
        let target = build(&target_vs);
        // Variables of a fresh store have distinct names, so this copy cannot mismatch.
        let _ = target_vs.copy(&critic_vs);
        target_vs.freeze();
        let encoder_opt = policy
            .encoder
            .as_ref()
            .map(|_| Adam::new(spec.lr, sorted_params(&policy.encoder_vs)));
        let actor_opt = Adam::new(spec.lr, sorted_params(&policy.actor_vs));
        let critic_opt = Adam::new(spec.lr, sorted_params(&critic_vs));
        let atoms = spec.support.values(device);
        Self {
            policy,
            critic_vs,
            critic,
            target_vs,
            target,
            encoder_opt,
            actor_opt,
            critic_opt,
            atoms,
            updates: 0,
        }
    }

    /// The spec.
    pub fn spec(&self) -> &AgentSpec {
        self.policy.spec()
    }

    /// Updates done.
    pub fn updates(&self) -> u64 {
        self.updates
    }

    /// Device of the parameters.
    pub fn device(&self) -> Device {
        self.policy.device()
    }

    /// Per-head values `[K, B]`: expectations of the distributions, or the scalar outputs.
    fn head_values(&self, out: &Tensor) -> Tensor {
        match self.spec().critic {
            CriticKind::Distributional => expectation(&out.softmax(-1, Kind::Float), &self.atoms),
            CriticKind::Scalar => out.squeeze_dim(-1),
        }
    }

    /// One D3rQ (or DrQ-v2) update at exploration std `std`: critic (and encoder) step, actor
    /// step on the detached encoding with the updated critic, then the EMA of the target.
    pub fn update(&mut self, batch: &Batch, std: f64) -> Result<UpdateStats, TchError> {
        self.update_marked(batch, std, &mut |_| {})
    }

    /// [`Agent::update`], calling `mark(phase)` as each phase ends ([`UPDATE_PHASES`], in that
    /// order), so a profiler can time them (on CPU libtorch runs each op before returning; on
    /// CUDA `mark` must synchronise).
    pub fn update_marked(
        &mut self,
        batch: &Batch,
        std: f64,
        mark: &mut dyn FnMut(&'static str),
    ) -> Result<UpdateStats, TchError> {
        let spec = *self.spec();
        let (h, tape) = self.policy.encode_for_update(&batch.obs)?;
        mark(UPDATE_PHASES[0]);
        let (target_mean, target) = tch::no_grad(|| {
            let h_next = self.policy.encode(&batch.next_obs);
            mark(UPDATE_PHASES[1]);
            let mu_next = self.policy.actor.mean(&h_next);
            let a_next = noisy_action(&mu_next, &batch.target_noise, std, spec.stddev_clip);
            let out = self.target.forward(&h_next, &a_next);
            match spec.critic {
                CriticKind::Distributional => {
                    let p_next = out.softmax(-1, Kind::Float);
                    let chosen = lower_mean_head(&p_next, &self.atoms);
                    let projected =
                        spec.support
                            .project(&chosen, &batch.reward, &batch.discount, &self.atoms);
                    let mean = expectation(&projected, &self.atoms).mean(Kind::Float);
                    (mean, projected)
                }
                CriticKind::Scalar => {
                    let v = out.squeeze_dim(-1).amin(0, false);
                    let t = &batch.reward + &batch.discount * v;
                    (t.mean(Kind::Float), t)
                }
            }
        });
        mark(UPDATE_PHASES[2]);

        let out = self.critic.forward(&h, &batch.action);
        let closs = match spec.critic {
            CriticKind::Distributional => critic_loss(&out, &target),
            CriticKind::Scalar => (out.squeeze_dim(-1) - target.unsqueeze(0))
                .square()
                .sum_dim_intlist(0, false, Kind::Float)
                .mean(Kind::Float),
        };
        let q_mean = tch::no_grad(|| self.head_values(&out).mean(Kind::Float));
        mark(UPDATE_PHASES[3]);

        // The encoder's gradients: from autograd, or (native kernels) from the gradient of h.
        let mut inputs: Vec<&Tensor> = Vec::new();
        match (&tape, &self.encoder_opt) {
            (Some(_), _) => inputs.push(&h),
            (None, Some(opt)) => inputs.extend(opt.params()),
            (None, None) => {}
        }
        let n_encoder = inputs.len();
        inputs.extend(self.critic_opt.params());
        let grads = Tensor::f_run_backward(&[&closs], &inputs, false, false)?;
        let encoder_grads = match (&tape, &self.encoder_opt) {
            (Some(tape), Some(opt)) => self.policy.encoder_grads(tape, &grads[0], opt.names())?,
            _ => grads[..n_encoder]
                .iter()
                .map(|g| g.shallow_clone())
                .collect(),
        };
        mark(UPDATE_PHASES[4]);
        if let Some(opt) = &mut self.encoder_opt {
            opt.step(&encoder_grads);
        }
        mark(UPDATE_PHASES[5]);
        self.critic_opt.step(&grads[n_encoder..]);
        mark(UPDATE_PHASES[6]);

        // Actor: on the encoding computed before the encoder step, detached, as DrQ-v2.
        let h = h.detach();
        let mu = self.policy.actor.mean(&h);
        let a = noisy_action(&mu, &batch.actor_noise, std, spec.stddev_clip);
        let q = self.head_values(&self.critic.forward(&h, &a));
        let aloss = actor_loss(&q);
        mark(UPDATE_PHASES[7]);
        let actor_params = self.actor_opt.params();
        let grads = Tensor::f_run_backward(&[&aloss], &actor_params, false, false)?;
        mark(UPDATE_PHASES[8]);
        self.actor_opt.step(&grads);
        mark(UPDATE_PHASES[9]);

        self.soft_update_target();
        mark(UPDATE_PHASES[10]);
        self.updates += 1;
        Ok(UpdateStats {
            critic_loss: closs.detach(),
            actor_loss: aloss.detach(),
            q_mean,
            target_mean,
        })
    }

    /// θ' ← (1 − τ) θ' + τ θ for every critic tensor (trunk, LayerNorm and heads).
    pub fn soft_update_target(&mut self) {
        let tau = self.spec().critic_tau;
        let online = sorted_params(&self.critic_vs);
        let target = sorted_params(&self.target_vs);
        tch::no_grad(|| {
            for ((_, mut t), (_, o)) in target.into_iter().zip(online.iter()) {
                let _ = t.lerp_(o, tau);
            }
        });
    }

    /// Q values `[K, B]` of the online critic for raw observations and actions (the expectation
    /// of each head's distribution, or its scalar), without gradients.
    pub fn q_values(&self, obs: &Tensor, action: &Tensor) -> Tensor {
        tch::no_grad(|| {
            let h = self.policy.encode(obs);
            self.head_values(&self.critic.forward(&h, action))
        })
    }

    /// Critic outputs `[K, B, out]` (logits or values) at encoded `h` and actions.
    pub fn critic_forward(&self, h: &Tensor, action: &Tensor) -> Tensor {
        self.critic.forward(h, action)
    }

    /// Every tensor a checkpoint holds: weights of encoder, actor, critic, target critic, and
    /// the three optimiser states.
    pub fn state_tensors(&self) -> Vec<(String, Tensor)> {
        let mut v = self.policy.named_weights();
        v.extend(named(&self.critic_vs, "critic"));
        v.extend(named(&self.target_vs, "critic_target"));
        if let Some(opt) = &self.encoder_opt {
            v.extend(opt.state("opt.encoder"));
        }
        v.extend(self.actor_opt.state("opt.actor"));
        v.extend(self.critic_opt.state("opt.critic"));
        v.push((
            "agent.updates".into(),
            Tensor::from_slice(&[self.updates as i64]),
        ));
        v
    }

    /// Restores [`Agent::state_tensors`]; `find` looks tensors up by name.
    pub fn load_state<'a>(
        &mut self,
        find: impl Fn(&str) -> Option<&'a Tensor> + Copy,
    ) -> Result<(), AgentStateError> {
        let mut weights = self.policy.named_weights();
        weights.extend(named(&self.critic_vs, "critic"));
        weights.extend(named(&self.target_vs, "critic_target"));
        for (name, mut dst) in weights {
            let src = find(&name).ok_or_else(|| AgentStateError::Missing(name.clone()))?;
            if src.size() != dst.size() {
                return Err(AgentStateError::Shape {
                    name,
                    got: src.size(),
                    expected: dst.size(),
                });
            }
            tch::no_grad(|| dst.f_copy_(src)).map_err(|e| AgentStateError::Torch(name, e))?;
        }
        if let Some(opt) = &mut self.encoder_opt {
            opt.load_state("opt.encoder", find)?;
        }
        self.actor_opt.load_state("opt.actor", find)?;
        self.critic_opt.load_state("opt.critic", find)?;
        let name = "agent.updates";
        let updates = find(name).ok_or_else(|| AgentStateError::Missing(name.into()))?;
        self.updates = updates
            .f_int64_value(&[0])
            .map_err(|e| AgentStateError::Torch(name.into(), e))? as u64;
        Ok(())
    }
}

#[cfg(test)]
mod tests;
