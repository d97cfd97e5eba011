//! `trainer actor --broker URL`: a remote actor. It joins a run from the broker alone (config,
//! task and observation kind come from the learner), takes an actor id and its own seed stream,
//! acts with the newest published weights — as the exported ONNX on the runtime's native engine,
//! through the acting core (`acting::Actor`), so what acts is what `trainer export` would
//! deploy — and sends each finished episode as one stream entry
//! (so a kill mid-episode leaves nothing partial). It waits while the learner's rate limiter
//! says the actors are ahead, and exits when the run finishes or the learner has been gone for
//! the timeout.

use std::collections::HashMap;
use std::time::{Duration, Instant};

use acting::{Actor, Exploration};
use prost::Message;
use tch::Device;

use super::error::BrokerError;
use super::keys::{meta, RunKeys, CURRENT_RUN, RUNS};
use super::link::{Link, Watch, WAIT_REPORT_EVERY};
use super::weights::decode_weights;
use super::wire::{encode_episode, EpisodeInfo, RunShape, PROTOCOL_VERSION};
use crate::agent::{AgentSpec, HostWeights, Policy};
use crate::config::Config;
use crate::env::make_env;
use crate::export::{policy_metadata, policy_model};
use crate::rng::Rng;
use crate::train::TrainError;

/// Seed streams of remote actors start here (local actors use 0..N, evaluation `u64::MAX`).
pub const REMOTE_SEED_STREAMS: u64 = 1 << 32;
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
    /// libtorch threads for turning weights into the runtime's graph.
    pub threads: usize,
    /// How often to look for newer weights within an episode (they are also fetched between
    /// episodes): each fetch moves the whole policy (MBs for pixels), so this sets the broker's
    /// outgoing bandwidth per actor.
    pub weights_every: Duration,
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
    ) -> Result<(Joined, Config), TrainError> {
        // Its waits for an unreachable broker print as they happen (a signal ends the
        // process: `trainer actor` has nothing to save).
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
        let toml = fields
            .get(meta::CONFIG)
            .ok_or_else(|| bad("no config".into()))?;
        let config = Config::from_toml_str(toml, &format!("the config of run {run}"))?;
        Ok((
            Joined {
                link,
                keys,
                run,
                timeout: options.learner_timeout,
            },
            config,
        ))
    }

    /// Waits until the learner lets actors start an episode, or the run is over.
    fn gate(&mut self, log: &mut dyn FnMut(&str)) -> Result<Gate, TrainError> {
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

    /// The published weights if they are not version `have`.
    fn newer_weights(
        &mut self,
        have: u64,
    ) -> Result<Option<(u64, crate::agent::HostWeights)>, TrainError> {
        let key = self.keys.weights();
        let version: Option<u64> = self.link.call("reading the weights version", |c| {
            redis::cmd("HGET").arg(&key).arg("version").query(c)
        })?;
        // Any other version is newer: a resumed learner publishes from a lower update count.
        if version.is_none_or(|v| v == have) {
            return Ok(None);
        }
        let blob: Option<Vec<u8>> = self.link.call("reading weights", |c| {
            redis::cmd("HGET").arg(&key).arg("blob").query(c)
        })?;
        let Some(blob) = blob else { return Ok(None) };
        Ok(Some(decode_weights(&blob).map_err(BrokerError::from)?))
    }

    fn send(&mut self, message: &[u8], steps: u64) -> Result<(), TrainError> {
        Ok(send_episode(&mut self.link, &self.keys, message, steps)?)
    }
}

/// Sends an encoded episode of `steps` steps to run `keys` and counts its steps (for the rate
/// limiter), in one transaction.
pub fn send_episode(
    link: &mut Link,
    keys: &RunKeys,
    message: &[u8],
    steps: u64,
) -> Result<(), BrokerError> {
    link.call("sending an episode", |c| {
        redis::pipe()
            .atomic()
            .cmd("XADD")
            .arg(keys.episodes())
            .arg("*")
            .arg("e")
            .arg(message)
            .ignore()
            .incr(keys.sent_steps(), steps)
            .ignore()
            .query::<()>(c)
    })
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
) -> Result<ActorSummary, TrainError> {
    let (mut joined, config) = Joined::join(options, log)?;
    let key = joined.keys.next_actor();
    let actor: u64 = joined.link.call("taking an actor id", |c| {
        redis::cmd("INCR").arg(&key).query(c)
    })?;
    let instance = instance_id();
    tch::set_num_threads(options.threads.max(1) as i32);
    let env = make_env(&config, false)?;
    let action_dim = env.action_dim();
    let shape = RunShape {
        run: joined.run.clone(),
        task: config.task.clone(),
        layout: env.obs_shape(),
        action_dim,
    };
    let mut versions = RuntimeVersions::new(&config, env.obs_shape(), action_dim)?;
    let exploration = Exploration {
        schedule: config.schedule()?,
        seed_steps: config.seed_steps(),
    };
    let seed_steps = exploration.seed_steps;
    let mut rng = Rng::for_stream(config.seed, REMOTE_SEED_STREAMS + actor);
    let mut first_seed = Some(rng.next_u64() as u32);
    let mut acting = Actor::new(env, exploration, rng);
    let mut version = 0u64;
    let mut sent = 0u64;
    log(&format!(
        "actor {actor} joined run {} on {} ({} {:?})",
        joined.run,
        joined.link.url(),
        config.task,
        config.obs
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
        if let Some((v, w)) = joined.newer_weights(version)? {
            acting.set_policy(versions.compile(v, &w)?, v)?;
            version = v;
        }
        if received >= seed_steps && version == 0 {
            // Past the seed phase, acting needs the learner's weights; they follow shortly.
            std::thread::sleep(POLL);
            continue;
        }
        let started = Instant::now();
        let mut checked = Instant::now();
        acting.reset(first_seed.take())?;
        let mut t = 0u64;
        loop {
            let step = received + t;
            if checked.elapsed() >= options.weights_every {
                checked = Instant::now();
                if let Some((v, w)) = joined.newer_weights(version)? {
                    acting.set_policy(versions.compile(v, &w)?, v)?;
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
            weights_version: version,
        };
        let message = encode_episode(&shape, episode, info);
        joined.send(&message, episode.len() as u64)?;
        log(&format!(
            "actor {actor}: episode {sent} return {ret:.1} ({} steps, {:.1} s, weights v{version}, {:.2} MB sent)",
            episode.len(),
            started.elapsed().as_secs_f64(),
            message.len() as f64 / 1e6
        ));
    }
}

/// Turns each published version's weights into what the runtime loads: the graph `trainer
/// export` writes for them, compiled for the native engine (checked against tract for the first
/// version only: the graph is the same for every version).
struct RuntimeVersions {
    policy: Policy,
    metadata: runtime::PolicyMetadata,
    task: String,
    checked: bool,
}

impl RuntimeVersions {
    fn new(
        config: &Config,
        obs: crate::obs_shape::ObsShape,
        action_dim: usize,
    ) -> Result<Self, TrainError> {
        let spec = AgentSpec::from_config(config, obs, action_dim).exported();
        let task = dmc::suite::get(&config.task)
            .and_then(|def| dmc::Env::new(def, &crate::env::xml_dir()))
            .map_err(crate::env::EnvError::from)?;
        let metadata = policy_metadata(config, obs, task.action_spec(), 0, None);
        Ok(RuntimeVersions {
            policy: Policy::new(spec, Device::Cpu),
            metadata,
            task: config.task.clone(),
            checked: false,
        })
    }

    fn compile(
        &mut self,
        version: u64,
        weights: &HostWeights,
    ) -> Result<runtime::Policy, TrainError> {
        self.policy.load_host_weights(weights)?;
        let bytes = policy_model(&self.policy, &self.metadata)?.encode_to_vec();
        let opts = runtime::LoadOptions {
            verify: !self.checked,
            ..runtime::LoadOptions::for_task(self.task.clone())
        };
        let policy =
            runtime::Policy::load_bytes(&bytes, format!("policy version {version}"), &opts)?;
        self.checked = true;
        Ok(policy)
    }
}
