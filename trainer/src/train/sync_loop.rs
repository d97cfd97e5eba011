//! `--actors 1`: DrQ-v2's synchronous loop. Per agent step: evaluate when due, act (uniform
//! during the seed steps, μ + σε after), update when due, step the environment; at an episode's
//! end, commit it to the replay, log it, evaluate and checkpoint when due, reset. A stop request
//! ends it at the next step with a checkpoint ([`crate::train::stop`]).

use std::time::Instant;

use acting::{Actor, Exploration};

use crate::env::{make_env, AgentEnv};
use crate::train::error::TrainError;
use crate::train::loop_end::LoopEnd;
use crate::train::session::Session;
use crate::train::stop::StopRequest;

/// Runs the loop until `train_frames`, then evaluates and checkpoints a last time; or, once
/// `stop` is requested, checkpoints at the next step (the episode in progress cut short into
/// the replay) and returns [`TrainError::Stopped`] ([`LoopEnd`]).
///
/// The actor is the acting core every loop shares ([`acting::Actor`]); its policy is the
/// learner's own libtorch policy rather than an exported version, as the learner updates it
/// every `update_every_steps` steps (a version costs 15–36 ms to export and compile against a
/// 0.1–2 ms forward: trainer/README, "Actors are the runtime").
pub fn run(s: &mut Session, env: Box<dyn AgentEnv>, stop: &StopRequest) -> Result<(), TrainError> {
    let mut eval_env = make_env(s.config(), s.config().save_gif)?;
    let prefetcher = s.prefetcher();
    let seed_steps = s.config().seed_steps();
    let train_steps = s.config().train_steps();
    let exploration = Exploration {
        schedule: s.schedule(),
        seed_steps,
    };
    let mut actor = Actor::new(env, exploration, s.actor_rng(0).clone());
    actor.reset(Some(s.episode_seed(0, s.counters().global_episode)))?;
    let mut ep_start = Instant::now();
    let mut replay_steps = s.replay().read().map(|r| r.steps_added()).unwrap_or(0);

    while s.counters().global_step < train_steps {
        if stop.is_requested() {
            s.set_actor_rng(0, actor.rng().clone());
            let cut = vec![actor.episode().clone()];
            return LoopEnd::Stopped { cut, broker: false }.checkpoint(s);
        }
        if s.eval_due() {
            s.evaluate(eval_env.as_mut())?;
        }
        // DrQ-v2's order: act, update, then step the environment with the action chosen
        // before the update.
        let step = s.counters().global_step;
        let mean = if step >= seed_steps {
            Some(s.agent().policy.act_mean_host(actor.observation())?)
        } else {
            None
        };
        actor.act_around(step, mean.as_deref());
        if s.update_due(step, replay_steps) {
            s.update(&prefetcher)?;
        }
        let stepped = actor.take_action()?;
        match &stepped.physics_error {
            Some(e) => s
                .progress()
                .note(&format!("warning: {e}; the episode ends here")),
            None => s.set_steps(step + 1),
        }
        if s.counters().global_step.is_multiple_of(64) {
            s.progress().set_frame(s.frame());
        }
        if stepped.last {
            {
                let mut replay = s.replay().write()?;
                replay.add_episode(actor.episode())?;
                replay_steps = replay.steps_added();
            }
            // Training frames per second: evaluation time inside the episode is left out.
            let ep_len = actor.episode().len() as u64;
            let seconds = ep_start.elapsed().as_secs_f64() - s.take_eval_seconds();
            let fps = (ep_len * s.config().action_repeat as u64) as f64 / seconds.max(1e-9);
            s.log_episode(actor.episode_return(), ep_len, fps, "local-0")?;
            s.set_actor_rng(0, actor.rng().clone());
            // An evaluation due at this frame runs before the checkpoint, so a checkpoint holds
            // the return of the very weights it stores (`trainer export` writes it as metadata).
            if s.eval_due() {
                s.evaluate(eval_env.as_mut())?;
                // Between episodes: no episode's frames/s includes it (the next one starts below).
                s.take_eval_seconds();
            }
            s.checkpoint_if_due()?;
            actor.reset(Some(s.episode_seed(0, s.counters().global_episode)))?;
            ep_start = Instant::now();
        }
    }
    s.set_actor_rng(0, actor.rng().clone());
    // The weights are checkpointed whether or not their evaluation could run.
    let final_eval = s.final_eval(eval_env.as_mut());
    LoopEnd::Finished.checkpoint(s)?;
    final_eval
}
