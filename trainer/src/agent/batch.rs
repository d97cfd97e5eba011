//! A training batch as tensors on the learner's device.

use tch::{Device, Kind, TchError, Tensor};

use crate::obs_shape::ObsShape;
use crate::replay::{BatchObs, HostBatch};

/// One batch of transitions (see [`HostBatch`] for the meaning of each field).
#[derive(Debug)]
pub struct Batch {
    /// x_t: `u8[B, C, H, W]` or `f32[B, S]`.
    pub obs: Tensor,
    /// a_t: `f32[B, A]`.
    pub action: Tensor,
    /// n-step return: `f32[B]`.
    pub reward: Tensor,
    /// n-step discount: `f32[B]`.
    pub discount: Tensor,
    /// x_{t+n}.
    pub next_obs: Tensor,
    /// ε of the target action: `f32[B, A]`.
    pub target_noise: Tensor,
    /// ε of the actor-update action: `f32[B, A]`.
    pub actor_noise: Tensor,
}

fn obs_tensor(obs: &BatchObs, shape: &[i64]) -> Result<Tensor, TchError> {
    match obs {
        BatchObs::Pixels(p) => Tensor::f_from_slice(p)?.f_view(shape),
        BatchObs::State(s) => Tensor::f_from_slice(s)?.f_view(shape),
    }
}

impl Batch {
    /// Builds the tensors of `host` on `device` (called on the sampler thread). With
    /// `channels_last`, pixel observations are laid out NHWC here, off the learner's thread.
    pub fn from_host(
        host: &HostBatch,
        device: Device,
        channels_last: bool,
    ) -> Result<Batch, TchError> {
        let b = host.size as i64;
        let a = host.action_dim as i64;
        let shape: Vec<i64> = match host.layout {
            ObsShape::Pixels {
                stack,
                height,
                width,
            } => vec![
                b,
                (stack * crate::obs_shape::FRAME_CHANNELS) as i64,
                height as i64,
                width as i64,
            ],
            ObsShape::State { dim } => vec![b, dim as i64],
        };
        let to = |t: Tensor| -> Result<Tensor, TchError> {
            if device == Device::Cpu {
                Ok(t)
            } else {
                t.f_to_device(device)
            }
        };
        let layout = |t: Tensor| -> Result<Tensor, TchError> {
            if channels_last && t.dim() == 4 {
                t.f_permute([0, 2, 3, 1])?
                    .f_contiguous()?
                    .f_permute([0, 3, 1, 2])
            } else {
                Ok(t)
            }
        };
        Ok(Batch {
            obs: to(layout(obs_tensor(&host.obs, &shape)?)?)?,
            next_obs: to(layout(obs_tensor(&host.next_obs, &shape)?)?)?,
            action: to(Tensor::f_from_slice(&host.action)?.f_view([b, a])?)?,
            reward: to(Tensor::f_from_slice(&host.reward)?.f_to_kind(Kind::Float)?)?,
            discount: to(Tensor::f_from_slice(&host.discount)?)?,
            target_noise: to(Tensor::f_from_slice(&host.target_noise)?.f_view([b, a])?)?,
            actor_noise: to(Tensor::f_from_slice(&host.actor_noise)?.f_view([b, a])?)?,
        })
    }
}
