//! Turning the policy's mean into the action taken while training (D3RQ.md, "Exploration"):
//! uniform random during the seed steps, then a = clamp(μ + σ ε, −1, 1) without noise clip.

use crate::agent::Policy;
use crate::env::AgentEnv;
use crate::replay::Episode;
use crate::rng::Rng;
use crate::train::TrainError;

/// One exploring step of an actor at agent step `step`: the training action (around `policy`'s
/// mean when one is given and the seed steps are over), the env step, and its record in
/// `episode`. Returns the reward and whether the episode is over (a physics error ends it, as
/// DrQ-v2's time limit would, without a step recorded).
pub fn act_and_record(
    policy: Option<&Policy>,
    env: &mut dyn AgentEnv,
    episode: &mut Episode,
    step: u64,
    seed_steps: u64,
    std: f64,
    rng: &mut Rng,
) -> Result<(f32, bool), TrainError> {
    let mean = match policy {
        Some(p) if step >= seed_steps => Some(p.act_mean_host(env.observation())?),
        _ => None,
    };
    let action = explore(
        mean.as_deref(),
        env.action_dim(),
        step,
        seed_steps,
        std,
        rng,
    );
    match env.step(&action) {
        Ok(out) => {
            episode.push(&action, out.reward, out.discount, env.replay_obs())?;
            Ok((out.reward, out.last))
        }
        Err(e) if e.is_physics() => Ok((0.0, true)),
        Err(e) => Err(e.into()),
    }
}

/// The training action at agent step `step`: uniform in [-1, 1] before `seed_steps`,
/// otherwise `mean` with Gaussian noise of std `std`, clamped.
pub fn explore(
    mean: Option<&[f32]>,
    action_dim: usize,
    step: u64,
    seed_steps: u64,
    std: f64,
    rng: &mut Rng,
) -> Vec<f32> {
    match mean {
        Some(mu) if step >= seed_steps => mu
            .iter()
            .map(|&m| (m as f64 + std * rng.normal()).clamp(-1.0, 1.0) as f32)
            .collect(),
        _ => (0..action_dim)
            .map(|_| rng.uniform_range(-1.0, 1.0) as f32)
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seed_steps_are_uniform_then_noisy_mean_clamped() {
        let mut rng = Rng::new(1);
        let uniform: Vec<f32> = (0..2000)
            .flat_map(|_| explore(Some(&[0.9]), 1, 10, 2000, 0.1, &mut rng))
            .collect();
        let mean = uniform.iter().sum::<f32>() / uniform.len() as f32;
        assert!(mean.abs() < 0.05, "uniform mean {mean}");
        assert!(
            uniform.iter().any(|&a| a < -0.9) && uniform.iter().all(|a| (-1.0..=1.0).contains(a))
        );
        let noisy: Vec<f32> = (0..2000)
            .flat_map(|_| explore(Some(&[0.9]), 1, 2000, 2000, 0.1, &mut rng))
            .collect();
        assert!(noisy.iter().all(|&a| a <= 1.0 && a > 0.4));
        assert!(noisy.contains(&1.0), "clamped at 1");
        let m = noisy.iter().sum::<f32>() / noisy.len() as f32;
        assert!((m - 0.88).abs() < 0.03, "mean {m}");
    }
}
