//! `--actors 1`: DrQ-v2's synchronous loop. Per agent step: evaluate when due, act (uniform
//! during the seed steps, μ + σε after), update when due, step the environment; at an episode's
//! end, commit it to the replay, log it, evaluate and checkpoint when due, reset. A stop request
//! ends it at the next step with a checkpoint ([`crate::train::stop`]).

use std::time::Instant;

use crate::env::{make_env, AgentEnv};
use crate::replay::Episode;
use crate::train::acting::explore;
use crate::train::error::TrainError;
use crate::train::loop_end::LoopEnd;
use crate::train::session::{Session, EVAL_STREAM};
use crate::train::stop::StopRequest;

/// Runs the loop until `train_frames`, then evaluates and checkpoints a last time; or, once
/// `stop` is requested, checkpoints at the next step (the episode in progress cut short into
/// the replay) and returns [`TrainError::Stopped`] ([`LoopEnd`]).
pub fn run(
    s: &mut Session,
    mut env: Box<dyn AgentEnv>,
    stop: &StopRequest,
) -> Result<(), TrainError> {
    let mut eval_env = make_env(s.config(), s.config().save_gif)?;
    let mut eval_seed = Some(s.env_seed(EVAL_STREAM));
    let prefetcher = s.prefetcher();
    let action_dim = env.action_dim();
    let seed_steps = s.config().seed_steps();
    let train_steps = s.config().train_steps();
    let mut rng = s.actor_rng(0).clone();
    let mut episode = Episode::new(s.layout(), action_dim);
    env.reset(Some(s.env_seed(0)))?;
    episode.start(env.replay_obs())?;
    let (mut ep_return, mut ep_len, mut ep_start) = (0.0f64, 0u64, Instant::now());
    let mut replay_steps = s.replay().read().map(|r| r.steps_added()).unwrap_or(0);

    while s.counters().global_step < train_steps {
        if stop.is_requested() {
            s.set_actor_rng(0, rng);
            let cut = vec![episode];
            return LoopEnd::Stopped { cut, broker: false }.checkpoint(s);
        }
        if s.eval_due() {
            s.evaluate(eval_env.as_mut(), eval_seed.take())?;
        }
        let step = s.counters().global_step;
        let std = s.schedule().value(step);
        let mean = if step >= seed_steps {
            Some(s.agent().policy.act_mean_host(env.observation())?)
        } else {
            None
        };
        let action = explore(mean.as_deref(), action_dim, step, seed_steps, std, &mut rng);
        if s.update_due(step, replay_steps) {
            s.update(&prefetcher)?;
        }
        let outcome = match env.step(&action) {
            Ok(out) => Some(out),
            Err(e) if e.is_physics() => {
                s.progress()
                    .note(&format!("warning: {e}; the episode ends here"));
                None
            }
            Err(e) => return Err(e.into()),
        };
        let last = match outcome {
            Some(out) => {
                episode.push(&action, out.reward, out.discount, env.replay_obs())?;
                ep_return += out.reward as f64;
                ep_len += 1;
                s.set_steps(step + 1);
                out.last
            }
            None => true,
        };
        if s.counters().global_step.is_multiple_of(64) {
            s.progress().set_frame(s.frame());
        }
        if last {
            {
                let mut replay = s.replay().write()?;
                replay.add_episode(&episode)?;
                replay_steps = replay.steps_added();
            }
            // Training frames per second: evaluation time inside the episode is left out.
            let seconds = ep_start.elapsed().as_secs_f64() - s.take_eval_seconds();
            let fps = (ep_len * s.config().action_repeat as u64) as f64 / seconds.max(1e-9);
            s.log_episode(ep_return, ep_len, fps, "local-0")?;
            s.set_actor_rng(0, rng.clone());
            // An evaluation due at this frame runs before the checkpoint, so a checkpoint holds
            // the return of the very weights it stores (`trainer export` writes it as metadata).
            if s.eval_due() {
                s.evaluate(eval_env.as_mut(), eval_seed.take())?;
                // Between episodes: no episode's frames/s includes it (the next one starts below).
                s.take_eval_seconds();
            }
            s.checkpoint_if_due()?;
            env.reset(None)?;
            episode.start(env.replay_obs())?;
            (ep_return, ep_len, ep_start) = (0.0, 0, Instant::now());
        }
    }
    s.set_actor_rng(0, rng);
    // The weights are checkpointed whether or not their evaluation could run.
    let final_eval = s.final_eval(eval_env.as_mut(), eval_seed);
    LoopEnd::Finished.checkpoint(s)?;
    final_eval
}
