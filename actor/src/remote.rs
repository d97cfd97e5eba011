//! The remote actor's loop. It joins a run from the broker alone (task, observation kind and
//! exploration come from the learner's description of the run), takes an actor id and its own
//! seed stream, acts with the newest published policy version — the ONNX `trainer export`
//! writes, on the runtime's native engine, through the acting core ([`acting::Actor`]), so
//! what acts is what is deployed — and sends each finished episode as one stream entry (so a
//! kill mid-episode leaves nothing partial). It waits while the learner's rate limiter says
//! the actors are ahead, and exits when the run finishes or the learner has been gone for the
//! timeout.

use std::collections::HashMap;
use std::time::{Duration, Instant};

use acting::env::make_env;
use acting::rng::Rng;
use acting::Actor;
use broker::keys::{meta, RunKeys, CURRENT_RUN, RUNS};
use broker::link::{Link, Watch, WAIT_REPORT_EVERY};
use broker::policy::decode_policy;
use broker::send::send_episode;
use broker::setup::{ActorSetup, REMOTE_SEED_STREAMS};
use broker::wire::{encode_episode, EpisodeInfo, RunShape, PROTOCOL_VERSION};
use broker::BrokerError;

use crate::error::ActorError;

/// Where run ids come from, for an actor given one the broker does not have.
const RUN_IDS: &str = "A run id is task/STAMP_sSEED, its run directory's last two parts \
                       (runs/cartpole_swingup/20250101_120000_s1 is cartpole_swingup/20250101_120000_s1); \
                       the learner prints it when it starts (`broker URL: run ID`), and without \
                       --run the actor joins the run started last";
/// How often the limits are polled while waiting.
const POLL: Duration = Duration::from_millis(50);

/// How a remote actor runs.
#[derive(Debug, Clone)]
pub struct ActorOptions {
    /// The broker's URL.
    pub url: String,
    /// The run to join (default: the one most recently started on the broker).
    pub run: Option<String>,
    /// How long to wait for a learner that is not (or no longer) there before exiting; also
    /// how long an unreachable broker is retried.
    pub learner_timeout: Duration,
    /// How often to look for a newer policy version within an episode (one is also fetched
    /// between episodes): each fetch moves the whole policy (MBs for pixels), so this sets the
    /// broker's outgoing bandwidth per actor.
    pub policy_every: Duration,
}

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

/// The run's view from an actor.
struct Joined {
    link: Link,
    keys: RunKeys,
    run: String,
    timeout: Duration,
}

enum Gate {
    /// Start an episode; this many steps were taken before it (by the learner or in the stream).
    Go(u64),
    Finished,
}

impl Joined {
    fn join(
        options: &ActorOptions,
        log: &mut dyn FnMut(&str),
    ) -> Result<(Joined, ActorSetup), ActorError> {
        // Its waits for an unreachable broker print as they happen (a signal ends the
        // process: an actor has nothing to save).
        let mut link = Link::open_watched(&options.url, options.learner_timeout, Watch::stderr())?;
        let started = Instant::now();
        let mut reported: Option<Instant> = None;
        let run = loop {
            let (current, runs): (Option<String>, Vec<String>) = link
                .call("looking up runs", |c| {
                    redis::pipe().get(CURRENT_RUN).smembers(RUNS).query(c)
                })?;
            match (&options.run, current) {
                (Some(want), _) if runs.contains(want) => break want.clone(),
                (Some(want), _) if !runs.is_empty() => {
                    return Err(BrokerError::NoRun(format!(
                        "run id {want:?} was not found on the broker {}; its runs: {}. {RUN_IDS}",
                        link.url(),
                        runs.join(", ")
                    ))
                    .into())
                }
                // The run started last, if its learner is alive: a dead learner's run stays
                // "current" on the broker until a new learner starts.
                (None, Some(current)) => {
                    let alive_key = RunKeys::new(&current).alive();
                    let alive: bool = link.call("looking up runs", |c| {
                        redis::cmd("EXISTS").arg(&alive_key).query(c)
                    })?;
                    if alive {
                        break current;
                    }
                }
                _ => {}
            }
            let waited = started.elapsed();
            if waited >= options.learner_timeout {
                let message = match &options.run {
                    Some(want) => format!(
                        "run id {want:?} was not found on the broker {} within {:.0} s (it has \
                         no runs); {RUN_IDS}",
                        link.url(),
                        waited.as_secs_f64()
                    ),
                    None => format!(
                        "no run with a live learner on the broker {} within {:.0} s; start the \
                         learner with `trainer train --broker URL ...` first (or join a \
                         resuming run with --run ID)",
                        link.url(),
                        waited.as_secs_f64()
                    ),
                };
                return Err(BrokerError::NoRun(message).into());
            }
            let what = match &options.run {
                Some(want) => format!("run {want:?}"),
                None => "a learner to publish a run".into(),
            };
            match reported {
                None => log(&format!(
                    "waiting for {what} on {} (for up to {:.0} s, --learner-timeout)",
                    link.url(),
                    options.learner_timeout.as_secs_f64()
                )),
                Some(t) if t.elapsed() >= WAIT_REPORT_EVERY => log(&format!(
                    "still waiting for {what} on {} after {:.0} s",
                    link.url(),
                    waited.as_secs_f64()
                )),
                Some(_) => {}
            }
            if reported.is_none_or(|t| t.elapsed() >= WAIT_REPORT_EVERY) {
                reported = Some(Instant::now());
            }
            std::thread::sleep(POLL * 4);
        };
        let keys = RunKeys::new(&run);
        let fields: HashMap<String, String> = link.call("reading the run", |c| {
            redis::cmd("HGETALL").arg(keys.meta()).query(c)
        })?;
        let bad = |reason: String| BrokerError::Run {
            run: run.clone(),
            reason,
        };
        let protocol = fields
            .get(meta::PROTOCOL)
            .ok_or_else(|| bad("no description (meta) on the broker".into()))?;
        if protocol != &PROTOCOL_VERSION.to_string() {
            return Err(bad(format!(
                "protocol version {protocol}, this build speaks {PROTOCOL_VERSION}: run the same d3rq version on every machine"
            ))
            .into());
        }
        let setup = fields
            .get(meta::ACTOR)
            .ok_or_else(|| bad("no actor setup".into()))?;
        let setup = ActorSetup::from_json(setup).map_err(|e| bad(e.to_string()))?;
        Ok((
            Joined {
                link,
                keys,
                run,
                timeout: options.learner_timeout,
            },
            setup,
        ))
    }

    /// Waits until the learner lets actors start an episode, or the run is over.
    fn gate(&mut self, log: &mut dyn FnMut(&str)) -> Result<Gate, ActorError> {
        let mut gone_since: Option<Instant> = None;
        let mut reported: Option<Instant> = None;
        loop {
            let keys = self.keys.clone();
            type Reply = (
                Option<String>,
                Option<u64>,
                Option<u64>,
                Option<u64>,
                Option<u64>,
                bool,
            );
            let (state, steps, remote, allowed, sent, alive): Reply =
                self.link.call("reading the rate limits", |c| {
                    redis::pipe()
                        .hget(keys.meta(), meta::STATE)
                        .hget(keys.limits(), "steps")
                        .hget(keys.limits(), "remote")
                        .hget(keys.limits(), "allowed")
                        .get(keys.sent_steps())
                        .exists(keys.alive())
                        .query(c)
                })?;
            if state.as_deref() == Some(meta::FINISHED) {
                return Ok(Gate::Finished);
            }
            if alive {
                gone_since = None;
                reported = None;
                if let (Some(steps), Some(allowed)) = (steps, allowed) {
                    // Episodes sent but not yet taken in count against the bound too.
                    let in_stream = sent.unwrap_or(0).saturating_sub(remote.unwrap_or(0));
                    if steps + in_stream < allowed {
                        return Ok(Gate::Go(steps + in_stream));
                    }
                }
            } else {
                let since = *gone_since.get_or_insert_with(Instant::now);
                if reported.is_none_or(|t| t.elapsed() >= WAIT_REPORT_EVERY) {
                    log(&format!(
                        "waiting for the learner of run {} (not seen for {:.0} s; giving up \
                         after {:.0} s, --learner-timeout)",
                        self.run,
                        since.elapsed().as_secs_f64(),
                        self.timeout.as_secs_f64()
                    ));
                    reported = Some(Instant::now());
                }
                if since.elapsed() >= self.timeout {
                    return Err(BrokerError::LearnerGone {
                        run: self.run.clone(),
                        waited: since.elapsed(),
                    }
                    .into());
                }
            }
            std::thread::sleep(POLL);
        }
    }

    /// The published policy version if it is not version `have`, loaded by the runtime.
    fn newer_policy(
        &mut self,
        have: u64,
        load: &mut PolicyLoader,
    ) -> Result<Option<(runtime::Policy, u64)>, ActorError> {
        let key = self.keys.policy();
        let version: Option<u64> = self.link.call("reading the policy version", |c| {
            redis::cmd("HGET").arg(&key).arg("version").query(c)
        })?;
        // Any other version is newer: a resumed learner publishes from a lower update count.
        if version.is_none_or(|v| v == have) {
            return Ok(None);
        }
        let blob: Option<Vec<u8>> = self.link.call("reading the policy", |c| {
            redis::cmd("HGET").arg(&key).arg("blob").query(c)
        })?;
        let Some(blob) = blob else { return Ok(None) };
        let (version, onnx) = decode_policy(&blob).map_err(BrokerError::from)?;
        Ok(Some((load.load(version, onnx)?, version)))
    }

    fn send(&mut self, message: &[u8], steps: u64) -> Result<(), ActorError> {
        Ok(send_episode(&mut self.link, &self.keys, message, steps)?)
    }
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
    let (mut joined, setup) = Joined::join(options, log)?;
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
    let mut loader = PolicyLoader {
        task: setup.task.clone(),
        checked: false,
    };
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
    loop {
        for note in joined.link.take_notes() {
            log(&note);
        }
        let received = match joined.gate(log)? {
            Gate::Go(steps) => steps,
            Gate::Finished => {
                log(&format!(
                    "run {} finished; actor {actor} sent {sent} episodes",
                    joined.run
                ));
                return Ok(ActorSummary {
                    run: joined.run,
                    actor,
                    episodes: sent,
                });
            }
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
        joined.send(&message, episode.len() as u64)?;
        log(&format!(
            "actor {actor}: episode {sent} return {ret:.1} ({} steps, {:.1} s, policy v{version}, {:.2} MB sent)",
            episode.len(),
            started.elapsed().as_secs_f64(),
            message.len() as f64 / 1e6
        ));
    }
}

/// Loads each published version's ONNX on the runtime's native engine, checked against tract
/// for the first version only (every version is the same graph with other weights).
struct PolicyLoader {
    task: String,
    checked: bool,
}

impl PolicyLoader {
    fn load(&mut self, version: u64, onnx: &[u8]) -> Result<runtime::Policy, ActorError> {
        let opts = runtime::LoadOptions {
            verify: !self.checked,
            ..runtime::LoadOptions::for_task(self.task.clone())
        };
        let policy = runtime::Policy::load_bytes(onnx, format!("policy version {version}"), &opts)?;
        self.checked = true;
        Ok(policy)
    }
}
