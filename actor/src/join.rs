//! An actor's side of a run on the broker: joining it (the run id, the protocol version, the
//! actors' setup), the rate limiter's gate before each episode and within it (with the
//! actor's progress report), the newest policy version,
//! and sending an episode.

use std::collections::HashMap;
use std::time::{Duration, Instant};

use broker::keys::{meta, RunKeys, CURRENT_RUN, RUNS};
use broker::link::{Link, Watch, WAIT_REPORT_EVERY};
use broker::policy::decode_policy;
use broker::send::send_episode;
use broker::setup::ActorSetup;
use broker::wire::PROTOCOL_VERSION;
use broker::BrokerError;

use crate::error::ActorError;
use crate::options::ActorOptions;
use crate::policy_loader::PolicyLoader;

/// Where run ids come from, for an actor given one the broker does not have.
const RUN_IDS: &str = "A run id is task/STAMP_sSEED, its run directory's last two parts \
                       (runs/cartpole_swingup/20250101_120000_s1 is cartpole_swingup/20250101_120000_s1); \
                       the learner prints it when it starts (`broker URL: run ID`), and without \
                       --run the actor joins the run started last";
/// How often the limits are polled while waiting.
pub(crate) const POLL: Duration = Duration::from_millis(50);

/// The run's view from an actor.
pub(crate) struct Joined {
    pub(crate) link: Link,
    pub(crate) keys: RunKeys,
    pub(crate) run: String,
    timeout: Duration,
}

pub(crate) enum Gate {
    /// Go on acting; this many steps are counted so far (taken in by the learner and in
    /// episodes in progress as it last read them, and those in the stream now).
    Go(u64),
    Finished,
}

impl Joined {
    /// Joins the run; `watch` hears about every wait for the broker and can end it.
    pub(crate) fn join(
        options: &ActorOptions,
        watch: Watch,
        log: &mut dyn FnMut(&str),
    ) -> Result<(Joined, ActorSetup), ActorError> {
        let mut link = Link::open_watched(&options.url, options.learner_timeout, watch)?;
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

    /// Waits until the learner's rate limiter lets actors take more steps, or the run is over.
    /// `progress` (actor id, steps of its episode in progress) is reported first: the learner
    /// counts those steps ([`broker::pace`]). Polls fast at first (the learner frees room with
    /// each update), then every 50 ms.
    pub(crate) fn gate(
        &mut self,
        progress: Option<(u64, u64)>,
        log: &mut dyn FnMut(&str),
    ) -> Result<Gate, ActorError> {
        let mut gone_since: Option<Instant> = None;
        let mut reported: Option<Instant> = None;
        let mut poll = Duration::from_millis(1);
        let mut report = progress;
        loop {
            let keys = self.keys.clone();
            // Starting an episode or going on within one: each has its bound.
            let bound = if progress.is_some() {
                "within"
            } else {
                "allowed"
            };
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
                    let mut p = redis::pipe();
                    if let Some((actor, steps)) = report {
                        p.hset(keys.acting(), actor, steps).ignore();
                    }
                    p.hget(keys.meta(), meta::STATE)
                        .hget(keys.limits(), "steps")
                        .hget(keys.limits(), "remote")
                        .hget(keys.limits(), bound)
                        .get(keys.sent_steps())
                        .exists(keys.alive())
                        .query(c)
                })?;
            report = None;
            if state.as_deref() == Some(meta::FINISHED) {
                return Ok(Gate::Finished);
            }
            if alive {
                gone_since = None;
                reported = None;
                if let (Some(steps), Some(allowed)) = (steps, allowed) {
                    // The episodes sent but not yet taken in count too, this actor's last one
                    // among them: a learner busy with an update publishes late.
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
            std::thread::sleep(poll);
            poll = (poll * 2).min(POLL);
        }
    }

    /// The published policy version if it is not version `have`, loaded by the runtime.
    pub(crate) fn newer_policy(
        &mut self,
        have: u64,
        load: &mut PolicyLoader,
    ) -> Result<Option<(runtime::Policy, u64)>, ActorError> {
        match self.newer_onnx(have)? {
            Some((version, onnx)) => Ok(Some((load.load(version, &onnx)?, version))),
            None => Ok(None),
        }
    }

    /// The published policy version and its ONNX, if it is not `have`.
    pub(crate) fn newer_onnx(&mut self, have: u64) -> Result<Option<(u64, Vec<u8>)>, ActorError> {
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
        Ok(Some((version, onnx.to_vec())))
    }

    pub(crate) fn send(
        &mut self,
        actor: u64,
        message: &[u8],
        steps: u64,
    ) -> Result<(), ActorError> {
        Ok(send_episode(
            &mut self.link,
            &self.keys,
            actor,
            message,
            steps,
        )?)
    }
}
