//! Checking an exported file against the network it came from: load it in the runtime (which
//! also cross-checks its native engine against tract), then compare the runtime's actions
//! with libtorch's forward on pseudo-random observations.

use std::path::Path;

use runtime::contract::{ObsKind, PolicyMetadata};
use runtime::{EngineKind, LoadOptions};
use tch::{Device, Tensor};

use crate::agent::{HostObs, Policy};
use crate::config::Precision;
use crate::rng::Rng;

/// Observations to feed both sides: uniform bytes (pixels) or standard normal floats (state),
/// `n` of them one after another.
#[derive(Debug, Clone, PartialEq)]
pub enum Observations {
    /// `u8[n · C·H·W]`.
    Pixels(Vec<u8>),
    /// `f32[n · S]`.
    State(Vec<f32>),
}

/// The most observations a check may compare: each goes through the runtime one at a time
/// (about a second per thousand pixel observations on a small CPU), and 16 already catch a
/// wrong layer.
pub const MAX_CHECK_OBSERVATIONS: usize = 1_000_000;

/// Observations go through libtorch this many at a time, so a check's memory does not grow
/// with its length (libtorch's activations of a million at once took 12.8 GB).
const CHECK_CHUNK: usize = 256;

impl Observations {
    /// `n` pseudo-random observations for the policy `meta` describes, from `seed`.
    pub fn random(meta: &PolicyMetadata, n: usize, seed: u64) -> Self {
        Self::random_from(meta, n, &mut Rng::new(seed))
    }

    /// The next `n` observations of `rng`'s stream: chunks drawn one after another are the
    /// observations [`Observations::random`] draws at once.
    pub fn random_from(meta: &PolicyMetadata, n: usize, rng: &mut Rng) -> Self {
        let len = n * meta.obs_shape.iter().product::<usize>();
        match meta.obs_kind {
            ObsKind::Pixels => {
                Observations::Pixels((0..len).map(|_| rng.below(256) as u8).collect())
            }
            ObsKind::State => {
                let mut v = vec![0.0; len];
                rng.fill_normal(&mut v);
                Observations::State(v)
            }
        }
    }

    /// Observation `i` of `n`.
    fn get(&self, i: usize, n: usize) -> HostObs<'_> {
        match self {
            Observations::Pixels(v) => {
                let k = v.len() / n;
                HostObs::Pixels(&v[i * k..(i + 1) * k])
            }
            Observations::State(v) => {
                let k = v.len() / n;
                HostObs::State(&v[i * k..(i + 1) * k])
            }
        }
    }
}

/// What a check found.
#[derive(Debug, Clone, PartialEq)]
pub struct Agreement {
    /// Observations compared.
    pub observations: usize,
    /// Largest |runtime − libtorch| over every action element.
    pub max_abs_diff: f32,
    /// The engine the runtime chose.
    pub engine: EngineKind,
    /// Why the runtime did not use its native engine, if it did not.
    pub native_unavailable: Option<String>,
}

/// libtorch's μ(enc(obs)) for `n` observations, `[n · A]`, computed in f32 on the CPU (an f32
/// twin of the policy when it computes in bf16 or lives on a GPU: the exported graph is the f32
/// network of the master weights, so that is what it must match).
pub fn reference_actions(
    policy: &Policy,
    obs: &Observations,
    n: usize,
) -> Result<Vec<f32>, tch::TchError> {
    let twin = f32_cpu_twin(policy)?;
    forward(twin.as_ref().unwrap_or(policy), obs, n)
}

/// An f32 CPU copy of `policy` where it computes otherwise (see [`reference_actions`]).
fn f32_cpu_twin(policy: &Policy) -> Result<Option<Policy>, tch::TchError> {
    let spec = policy.spec();
    let needs_twin = spec.precision != Precision::F32
        || spec.mlp_precision != Precision::F32
        || policy.device() != Device::Cpu;
    if !needs_twin {
        return Ok(None);
    }
    let mut p = Policy::new(spec.exported(), Device::Cpu);
    p.load_host_weights(&policy.host_weights()?)?;
    Ok(Some(p))
}

fn forward(policy: &Policy, obs: &Observations, n: usize) -> Result<Vec<f32>, tch::TchError> {
    let shape = policy.spec().obs.batch_shape(n as i64);
    let batch = match obs {
        Observations::Pixels(v) => Tensor::f_from_slice(v)?.f_view(shape.as_slice())?,
        Observations::State(v) => Tensor::f_from_slice(v)?.f_view(shape.as_slice())?,
    };
    Vec::<f32>::try_from(policy.act_mean(&batch).f_flatten(0, -1)?)
}

/// Loads `path` in the runtime for `meta.task`, checks that it reads back `meta` exactly, and
/// compares its actions with `policy`'s on `n` observations from `seed`. `Err` says why the
/// file is not right.
pub fn check_file(
    policy: &Policy,
    meta: &PolicyMetadata,
    path: &Path,
    n: usize,
    seed: u64,
) -> Result<Agreement, String> {
    let mut loaded = runtime::Policy::load_with(path, &LoadOptions::for_task(meta.task.clone()))
        .map_err(|e| format!("the runtime refuses it: {e}"))?;
    let info = loaded.info().clone();
    if info.metadata.as_ref() != Some(meta) {
        return Err(format!(
            "its metadata reads back as {:?}, not {meta:?}",
            info.metadata
        ));
    }
    if n > MAX_CHECK_OBSERVATIONS {
        return Err(format!(
            "{n} observations to check is more than {MAX_CHECK_OBSERVATIONS}, the most a check \
             compares"
        ));
    }
    let twin = f32_cpu_twin(policy).map_err(|e| format!("libtorch: {e}"))?;
    let reference = twin.as_ref().unwrap_or(policy);
    let mut rng = Rng::new(seed);
    let a = meta.action_dim();
    let mut max_abs_diff = 0.0f32;
    for start in (0..n).step_by(CHECK_CHUNK) {
        let k = CHECK_CHUNK.min(n - start);
        let obs = Observations::random_from(meta, k, &mut rng);
        let expected = forward(reference, &obs, k).map_err(|e| format!("libtorch: {e}"))?;
        for j in 0..k {
            let i = start + j;
            let got = match obs.get(j, k) {
                HostObs::Pixels(p) => loaded.act(p),
                HostObs::State(s) => loaded.act(s),
            }
            .map_err(|e| format!("observation {i}: {e}"))?;
            for (g, e) in got.iter().zip(&expected[j * a..(j + 1) * a]) {
                let d = (g - e).abs();
                // NaN compares false: count it as a disagreement.
                if d.is_nan() {
                    return Err(format!("observation {i}: runtime {got:?}, libtorch NaN"));
                }
                max_abs_diff = max_abs_diff.max(d);
            }
        }
    }
    Ok(Agreement {
        observations: n,
        max_abs_diff,
        engine: info.engine,
        native_unavailable: info.native_unavailable,
    })
}
