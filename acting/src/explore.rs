//! DrQ-v2's exploration (D3RQ.md, "Exploration"): uniform random actions during the seed
//! steps, then a = clamp(μ + σ ε, −1, 1) around the policy's mean, without noise clip.

use crate::rng::Rng;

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
    let mut action = Vec::with_capacity(action_dim);
    explore_into(mean, action_dim, step, seed_steps, std, rng, &mut action);
    action
}

/// [`explore`] into `action` (cleared first), for a loop that keeps one buffer.
pub fn explore_into(
    mean: Option<&[f32]>,
    action_dim: usize,
    step: u64,
    seed_steps: u64,
    std: f64,
    rng: &mut Rng,
    action: &mut Vec<f32>,
) {
    action.clear();
    match mean {
        Some(mu) if step >= seed_steps => action.extend(
            mu.iter()
                .map(|&m| (m as f64 + std * rng.normal()).clamp(-1.0, 1.0) as f32),
        ),
        _ => action.extend((0..action_dim).map(|_| rng.uniform_range(-1.0, 1.0) as f32)),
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
