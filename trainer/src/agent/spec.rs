//! What an agent is built from: observation shape, action size and the config's agent keys.

use crate::config::{Config, ConvKernels, CriticKind, ObsMode, Precision};
use crate::distributional::Support;
use crate::obs_shape::ObsShape;

/// Everything that sizes and drives the agent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AgentSpec {
    /// Observation shape.
    pub obs: ObsShape,
    /// Action dimension.
    pub action_dim: i64,
    /// Trunk output size.
    pub feature_dim: i64,
    /// Hidden size of the policy and critic MLPs.
    pub hidden_dim: i64,
    /// Distributional or scalar critic.
    pub critic: CriticKind,
    /// Value support (distributional critic).
    pub support: Support,
    /// Adam learning rate of all three optimisers.
    pub lr: f64,
    /// Target EMA rate τ.
    pub critic_tau: f64,
    /// Clip c of the target/actor-update noise.
    pub stddev_clip: f64,
    /// Encoder compute precision.
    pub precision: Precision,
    /// Precision of the Linear layers (trunks, policy, critic heads).
    pub mlp_precision: Precision,
    /// Encoder memory format.
    pub channels_last: bool,
    /// The encoder's convolutions on the native kernels where it runs on the CPU
    /// (`conv_kernels`, resolved).
    pub native_convs: bool,
}

impl AgentSpec {
    /// This spec as the exported graph computes it: f32 and channels first whatever the
    /// training precision (bf16 compute keeps f32 master weights, which are what checkpoints
    /// hold and the learner publishes).
    pub fn exported(self) -> Self {
        AgentSpec {
            precision: Precision::F32,
            mlp_precision: Precision::F32,
            channels_last: false,
            ..self
        }
    }

    /// The spec of `config` for an environment with these observations and actions.
    pub fn from_config(config: &Config, obs: ObsShape, action_dim: usize) -> Self {
        debug_assert_eq!(
            matches!(obs, ObsShape::Pixels { .. }),
            config.obs == ObsMode::Pixels
        );
        Self {
            obs,
            action_dim: action_dim as i64,
            feature_dim: config.feature_dim as i64,
            hidden_dim: config.hidden_dim as i64,
            critic: config.critic,
            support: Support {
                v_min: config.v_min,
                v_max: config.v_max(),
                atoms: config.num_atoms as i64,
            },
            lr: config.lr,
            critic_tau: config.critic_tau,
            stddev_clip: config.stddev_clip,
            // Unresolved `auto` takes the CPU's answer; a run resolves it for its device first.
            precision: config.precision.resolve(tch::Device::Cpu),
            mlp_precision: config.mlp_precision.resolve(tch::Device::Cpu),
            channels_last: config.channels_last,
            // `native` where it cannot run was refused when the run started.
            native_convs: config
                .conv_kernels
                .resolve(config.precision.resolve(tch::Device::Cpu))
                == Ok(ConvKernels::Native),
        }
    }

    /// Outputs per critic head.
    pub fn critic_outputs(&self) -> i64 {
        match self.critic {
            CriticKind::Distributional => self.support.atoms,
            CriticKind::Scalar => 1,
        }
    }
}
