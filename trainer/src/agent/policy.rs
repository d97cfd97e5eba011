//! The acting half of the agent (encoder + actor), also what each distributed actor thread
//! holds a copy of, and what an ONNX export reads by name.

use tch::nn::VarStore;
use tch::{Device, TchError, Tensor};

use super::spec::AgentSpec;
use crate::nets::native_conv::NativeConvError;
use crate::nets::{Actor, Encoder, EncoderTape};
use crate::obs_shape::ObsShape;

/// Encoder (pixels only) and actor with their parameter stores.
#[derive(Debug)]
pub struct Policy {
    pub(crate) spec: AgentSpec,
    pub(crate) encoder_vs: VarStore,
    pub(crate) encoder: Option<Encoder>,
    pub(crate) repr_dim: i64,
    pub(crate) actor_vs: VarStore,
    pub(crate) actor: Actor,
}

/// Sorted `(prefix.name, tensor)` pairs of a store (shallow: they share storage).
pub(crate) fn named(vs: &VarStore, prefix: &str) -> Vec<(String, Tensor)> {
    let mut v: Vec<(String, Tensor)> = vs
        .variables()
        .into_iter()
        .map(|(k, t)| (format!("{prefix}.{k}"), t))
        .collect();
    v.sort_by(|a, b| a.0.cmp(&b.0));
    v
}

fn torch_error(e: NativeConvError) -> TchError {
    TchError::Torch(e.to_string())
}

impl Policy {
    /// A freshly initialised policy on `device`.
    pub fn new(spec: AgentSpec, device: Device) -> Self {
        let encoder_vs = VarStore::new(device);
        let (encoder, repr_dim) = match spec.obs {
            ObsShape::Pixels { height, width, .. } => {
                let e = Encoder::new(
                    &encoder_vs.root(),
                    spec.obs.dims()[0] as i64,
                    height as i64,
                    width as i64,
                    spec.precision,
                    spec.channels_last,
                    spec.native_convs && device == Device::Cpu,
                );
                let d = e.repr_dim();
                (Some(e), d)
            }
            ObsShape::State { dim } => (None, dim as i64),
        };
        let actor_vs = VarStore::new(device);
        let actor = Actor::new(
            &actor_vs.root(),
            repr_dim,
            spec.action_dim,
            spec.feature_dim,
            spec.hidden_dim,
            spec.mlp_precision.kind(),
        );
        Self {
            spec,
            encoder_vs,
            encoder,
            repr_dim,
            actor_vs,
            actor,
        }
    }

    /// The spec it was built from.
    pub fn spec(&self) -> &AgentSpec {
        &self.spec
    }

    /// Length of the representation the trunks take.
    pub fn repr_dim(&self) -> i64 {
        self.repr_dim
    }

    /// Device of the parameters.
    pub fn device(&self) -> Device {
        self.actor_vs.device()
    }

    /// h = enc(obs) for pixels (u8 or float 0..255), the observation itself for states.
    pub fn encode(&self, obs: &Tensor) -> Tensor {
        match &self.encoder {
            Some(e) => e.forward(obs),
            None => obs.shallow_clone(),
        }
    }

    /// h = enc(obs) for an update: through autograd (the tape `None`), or on the native
    /// kernels, where `h` is a leaf requiring grad and the tape turns its gradient into the
    /// encoder's ([`Policy::encoder_grads`]).
    pub fn encode_for_update(
        &self,
        obs: &Tensor,
    ) -> Result<(Tensor, Option<EncoderTape>), TchError> {
        match &self.encoder {
            Some(e) if e.is_native() => {
                let (h, tape) = e.forward_native(obs, true).map_err(torch_error)?;
                Ok((h.set_requires_grad(true), tape))
            }
            _ => Ok((self.encode(obs), None)),
        }
    }

    /// The encoder's gradients from the native `tape` and `dh`, in the order of `names`.
    pub fn encoder_grads<'a>(
        &self,
        tape: &EncoderTape,
        dh: &Tensor,
        names: impl Iterator<Item = &'a str>,
    ) -> Result<Vec<Tensor>, TchError> {
        let encoder = self
            .encoder
            .as_ref()
            .ok_or_else(|| TchError::Torch("a native tape without an encoder (a bug)".into()))?;
        let mut by_name = encoder.backward_native(tape, dh).map_err(torch_error)?;
        names
            .map(|name| {
                let at = by_name.iter().position(|(n, _)| n == name).ok_or_else(|| {
                    TchError::Torch(format!("no native gradient for encoder variable {name}"))
                })?;
                Ok(by_name.swap_remove(at).1)
            })
            .collect()
    }

    /// μ(enc(obs)), without gradient: `[B, A]` in [-1, 1].
    pub fn act_mean(&self, obs: &Tensor) -> Tensor {
        tch::no_grad(|| self.actor.mean(&self.encode(obs)))
    }

    /// μ for one observation given as host data (`u8` pixels or `f32` state).
    pub fn act_mean_host(&self, obs: HostObs<'_>) -> Result<Vec<f32>, TchError> {
        let shape = self.spec.obs.batch_shape(1);
        let t = match obs {
            HostObs::Pixels(p) => Tensor::f_from_slice(p)?.f_view(shape.as_slice())?,
            HostObs::State(s) => Tensor::f_from_slice(s)?.f_view(shape.as_slice())?,
        };
        let mu = self.act_mean(&t.f_to_device(self.device())?);
        Vec::<f32>::try_from(mu.f_to_device(Device::Cpu)?.f_flatten(0, -1)?)
    }

    /// Encoder and actor weights by name: `encoder.convnet.{0,2,4,6}.{weight,bias}` (pixels
    /// only), `actor.trunk.0.*` (Linear), `actor.trunk.1.*` (LayerNorm),
    /// `actor.policy.{0,2,4}.*` (Linear, PyTorch `[out, in]` weights). Shallow copies.
    pub fn named_weights(&self) -> Vec<(String, Tensor)> {
        let mut v = named(&self.encoder_vs, "encoder");
        v.extend(named(&self.actor_vs, "actor"));
        v
    }

    /// Deep copies of the weights on the CPU (what actor threads receive).
    pub fn snapshot(&self) -> Vec<(String, Tensor)> {
        tch::no_grad(|| {
            self.named_weights()
                .into_iter()
                .map(|(k, t)| (k, t.to_device(Device::Cpu).copy()))
                .collect()
        })
    }

    /// Copies weights from a snapshot (names as in [`Policy::named_weights`]).
    pub fn load_snapshot(&mut self, snapshot: &[(String, Tensor)]) -> Result<(), TchError> {
        let mine = self.named_weights();
        if mine.len() != snapshot.len() {
            return Err(TchError::Shape(format!(
                "policy snapshot has {} tensors, this policy {}",
                snapshot.len(),
                mine.len()
            )));
        }
        tch::no_grad(|| {
            for ((name, mut dst), (src_name, src)) in mine.into_iter().zip(snapshot) {
                if &name != src_name || dst.size() != src.size() {
                    return Err(TchError::Shape(format!(
                        "policy snapshot tensor {src_name} {:?} does not match {name} {:?}",
                        src.size(),
                        dst.size()
                    )));
                }
                dst.f_copy_(src)?;
            }
            Ok(())
        })
    }
}

/// Policy weights as plain host data (shareable between threads, unlike tensors).
#[derive(Debug, Clone, PartialEq)]
pub struct HostWeights {
    /// `(name, shape, values)`, in [`Policy::named_weights`] order.
    pub tensors: Vec<(String, Vec<i64>, Vec<f32>)>,
}

impl Policy {
    /// Gives every parameter of a fresh (orthogonally initialised) policy an effect on its
    /// actions, from the global libtorch seed: random biases and LayerNorm gains around 1
    /// (they start at 0 and 1), and the last actor layer scaled 6× so the actions spread over
    /// tanh's range as a trained policy's do (at init they stay within about ±0.1). For the
    /// exporter's tests and demos of untrained policies: a transposed, swapped or dropped
    /// bias or norm parameter then changes the output.
    pub fn spread_weights(&self) {
        tch::no_grad(|| {
            for (name, mut t) in self.named_weights() {
                if name.ends_with(".bias") {
                    t.copy_(&(t.randn_like() * 0.1));
                } else if name == "actor.trunk.1.weight" {
                    t.copy_(&(t.randn_like() * 0.2 + 1.0));
                } else if name == "actor.policy.4.weight" {
                    let _ = t.g_mul_scalar_(6.0);
                }
            }
        });
    }

    /// Copies the weights to host memory.
    pub fn host_weights(&self) -> Result<HostWeights, TchError> {
        let tensors = tch::no_grad(|| {
            self.named_weights()
                .into_iter()
                .map(|(name, t)| {
                    let shape = t.size();
                    let values =
                        Vec::<f32>::try_from(t.f_to_device(Device::Cpu)?.f_flatten(0, -1)?)?;
                    Ok((name, shape, values))
                })
                .collect::<Result<Vec<_>, TchError>>()
        })?;
        Ok(HostWeights { tensors })
    }

    /// Loads weights copied by [`Policy::host_weights`].
    pub fn load_host_weights(&mut self, weights: &HostWeights) -> Result<(), TchError> {
        let snapshot = weights
            .tensors
            .iter()
            .map(|(name, shape, values)| {
                Ok((
                    name.clone(),
                    Tensor::f_from_slice(values)?.f_view(shape.as_slice())?,
                ))
            })
            .collect::<Result<Vec<_>, TchError>>()?;
        self.load_snapshot(&snapshot)
    }
}

/// One observation on the host (defined with the environments, in `acting`).
pub use acting::env::HostObs;
