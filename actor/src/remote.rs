//! The remote actor's loop. It joins a run from the broker alone (task, observation kind and
//! exploration come from the learner's description of the run), takes an actor id and its own
//! seed stream, acts with the newest published policy version — the ONNX `trainer export`
//! writes, on the runtime's native engine, through the acting core ([`acting::Actor`]), so
//! what acts is what is deployed — and sends each finished episode as one stream entry (so a
//! kill mid-episode leaves nothing partial). It reports its progress every few steps and
//! waits while the learner's rate limiter says the actors are ahead ([`broker::pace`]), and
//! exits when the run finishes or the learner has been gone for the timeout.

use std::time::Instant;

use acting::env::make_env;
use acting::rng::Rng;
use acting::Actor;
use broker::link::Watch;
use broker::pace::REPORT_EVERY;
use broker::setup::REMOTE_SEED_STREAMS;
use broker::wire::{encode_episode, EpisodeInfo, RunShape};
use broker::BrokerError;

use crate::error::ActorError;
use crate::join::{Gate, Joined, POLL};
pub use crate::options::ActorOptions;
use crate::policy_loader::PolicyLoader;

/// What a remote actor did.
#[derive(Debug, Clone, PartialEq)]
pub struct ActorSummary {
    /// The run it joined.
    pub run: String,
    /// Its actor id.
    pub actor: u64,
    /// Episodes sent.
    pub episodes: u64,
}

/// A random id for this process (episodes are told apart by it and their counter).
fn instance_id() -> u64 {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0);
    Rng::new(nanos ^ (u64::from(std::process::id()) << 32)).next_u64()
}

/// Joins a run on the broker and acts until it finishes. `log` receives one line per event.
pub fn run_actor(
    options: &ActorOptions,
    log: &mut dyn FnMut(&str),
) -> Result<ActorSummary, ActorError> {
    // Its waits for an unreachable broker print as they happen (a signal ends the process: an
    // actor has nothing to save).
    let (mut joined, setup) = Joined::join(options, Watch::stderr(), log)?;
    let key = joined.keys.next_actor();
    let actor: u64 = joined.link.call("taking an actor id", |c| {
        redis::cmd("INCR").arg(&key).query(c)
    })?;
    let instance = instance_id();
    let env_spec = setup.env_spec().map_err(BrokerError::from)?;
    let exploration = setup.exploration().map_err(BrokerError::from)?;
    let env = make_env(&env_spec, false)?;
    let shape = RunShape {
        run: joined.run.clone(),
        task: setup.task.clone(),
        layout: env.obs_shape(),
        action_dim: env.action_dim(),
    };
    let mut loader = PolicyLoader::new(setup.task.clone());
    let seed_steps = exploration.seed_steps;
    let mut rng = Rng::for_stream(setup.seed, REMOTE_SEED_STREAMS + actor);
    let mut first_seed = Some(rng.next_u64() as u32);
    let mut acting = Actor::new(env, exploration, rng);
    let mut version = 0u64;
    let mut sent = 0u64;
    log(&format!(
        "actor {actor} joined run {} on {} ({} {})",
        joined.run,
        joined.link.url(),
        setup.task,
        setup.obs
    ));
    let finished = |joined: Joined, sent: u64, log: &mut dyn FnMut(&str)| {
        log(&format!(
            "run {} finished; actor {actor} sent {sent} episodes",
            joined.run
        ));
        ActorSummary {
            run: joined.run,
            actor,
            episodes: sent,
        }
    };
    loop {
        for note in joined.link.take_notes() {
            log(&note);
        }
        let received = match joined.gate(None, log)? {
            Gate::Go(steps) => steps,
            Gate::Finished => return Ok(finished(joined, sent, log)),
        };
        if let Some((policy, v)) = joined.newer_policy(version, &mut loader)? {
            acting.set_policy(policy, v)?;
            version = v;
        }
        if received >= seed_steps && version == 0 {
            // Past the seed phase, acting needs the learner's policy; it follows shortly.
            std::thread::sleep(POLL);
            continue;
        }
        let started = Instant::now();
        let mut checked = Instant::now();
        acting.reset(first_seed.take())?;
        let mut t = 0u64;
        loop {
            if t > 0 && t.is_multiple_of(REPORT_EVERY) {
                // Held to the learner's ratio within the episode, as local actors are.
                if let Gate::Finished = joined.gate(Some((actor, t)), log)? {
                    return Ok(finished(joined, sent, log));
                }
            }
            // The exploration schedule's step: from the count at the episode's start.
            let step = received + t;
            if checked.elapsed() >= options.policy_every {
                checked = Instant::now();
                if let Some((policy, v)) = joined.newer_policy(version, &mut loader)? {
                    acting.set_policy(policy, v)?;
                    version = v;
                }
            }
            t += 1;
            if acting.step(step)?.last {
                break;
            }
        }
        let episode = acting.episode();
        if episode.is_empty() {
            continue;
        }
        let ret = acting.episode_return();
        sent += 1;
        let info = EpisodeInfo {
            actor,
            instance,
            seq: sent,
            episode_return: ret,
            seconds: started.elapsed().as_secs_f64(),
            policy_version: version,
        };
        let message = encode_episode(&shape, episode, info);
        joined.send(actor, &message, episode.len() as u64)?;
        log(&format!(
            "actor {actor}: episode {sent} return {ret:.1} ({} steps, {:.1} s, policy v{version}, {:.2} MB sent)",
            episode.len(),
            started.elapsed().as_secs_f64(),
            message.len() as f64 / 1e6
        ));
    }
}
