//! Turning the policy's mean into the action taken while training (D3RQ.md, "Exploration"):
//! uniform random during the seed steps, then a = clamp(μ + σ ε, −1, 1) without noise clip.
//! [`act_and_record`] is the libtorch acting path that actor threads took before they acted on
//! the runtime (`acting::Actor`); `trainer-lab bench-acting` keeps it as its baseline.

use crate::agent::Policy;
use crate::env::AgentEnv;
use crate::replay::Episode;
use crate::rng::Rng;
use crate::train::TrainError;
pub use acting::explore::explore;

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
