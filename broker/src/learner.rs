//! The learner's side of the broker: it publishes the run (config, actor setup), its heartbeat,
//! the rate limiter's bounds and the policy versions, and reads whole episodes from the run's stream,
//! dropping (with the reason) anything that is not this run's, and any episode seen before.
//! The stream cursor and the episodes seen are checkpointed ([`BrokerCursor`]), so a resumed
//! learner continues after the last episode its checkpoint holds: nothing lost, nothing read twice.

use std::collections::{BTreeMap, HashMap};
use std::time::{Duration, Instant};

use redis::streams::StreamReadReply;
use redis::Value;
use serde::{Deserialize, Serialize};

use acting::episode::Episode;
use acting::stop::StopRequest;

use crate::error::BrokerError;
use crate::keys::{meta, RunKeys, CURRENT_RUN, RUNS};
use crate::link::{redact, Link, Watch};
use crate::pace::InFlight;
use crate::policy::encode_policy;
use crate::setup::ActorSetup;
use crate::wire::{decode_episode, EpisodeInfo, RunShape, PROTOCOL_VERSION};

/// How long the learner's heartbeat key lives without renewal; actors treat its absence as
/// "learner not running".
const ALIVE_MS: u64 = 15_000;
/// How often the learner renews it (and republishes the run, which restores a broker that
/// restarted empty).
const HEARTBEAT: Duration = Duration::from_secs(1);
/// `KEYS[1]` meta, `KEYS[2]` sent_steps, `ARGV[1]` steps received: adds them to sent_steps
/// when the meta is missing (a new run, or a broker that lost the run's keys).
const RESTORE_SENT_STEPS: &str =
    "if redis.call('EXISTS', KEYS[1]) == 0 then redis.call('INCRBY', KEYS[2], ARGV[1]) end return 0";
/// How often the stream is polled.
const POLL: Duration = Duration::from_millis(20);
/// How often the actors' episodes in progress are read.
const ACTING_POLL: Duration = Duration::from_millis(5);
/// A progress report unchanged this long is a dead actor's (a live one reports every
/// [`crate::pace::REPORT_EVERY`] steps, and waits for the learner only while it updates): it is
/// deleted and no longer counted.
const ACTING_STALE: Duration = Duration::from_secs(30);
/// Episodes read per poll (a pixel episode is a few MB).
const READ_COUNT: usize = 16;
/// How long the learner keeps retrying an unreachable broker before it stops with a checkpoint.
pub const LEARNER_RETRY: Duration = Duration::from_secs(300);

/// Where the learner is in the run's episode stream, checkpointed with the run.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct BrokerCursor {
    /// The run id on the broker.
    pub run: String,
    /// Id of the last stream entry consumed (`0` before the first).
    pub last_id: String,
    /// Per actor process (instance, hex), the last episode counter taken.
    pub seen: BTreeMap<String, u64>,
    /// Highest actor id handed out, restored on a broker that lost its data.
    pub max_actor: u64,
    /// Steps of the remote episodes taken.
    #[serde(default)]
    pub received_steps: u64,
}

/// An episode taken from the broker.
#[derive(Debug)]
pub struct Received {
    /// The episode, whole.
    pub episode: Episode,
    /// Who collected it.
    pub info: EpisodeInfo,
}

/// What the learner tells the broker about its run.
#[derive(Debug, Clone)]
pub struct RunDescription {
    /// The run's resolved config as TOML (for people reading the broker).
    pub config_toml: String,
    /// What actors build and act with.
    pub actor: ActorSetup,
}

/// The learner's connection to its run on the broker.
pub struct LearnerBroker {
    link: Link,
    keys: RunKeys,
    shape: RunShape,
    description: RunDescription,
    cursor: BrokerCursor,
    last_heartbeat: Option<Instant>,
    last_poll: Option<Instant>,
    last_limits: Option<(u64, u64, u64)>,
    /// Per actor, its last progress report and when the learner first read that value.
    acting: HashMap<String, (u64, Instant)>,
    last_acting_read: Option<Instant>,
    in_flight: InFlight,
    notes: Vec<String>,
    dropped: u64,
    pulse: Pulse,
}

/// A thread that keeps the learner's heartbeat key alive on its own connection, so that a long
/// evaluation or update (pixel evaluations take minutes on a small CPU) never makes the actors
/// think the learner is gone. It stops when dropped.
struct Pulse {
    stop: StopRequest,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Pulse {
    fn start(url: &str, key: String) -> Result<Pulse, BrokerError> {
        let stop = StopRequest::new();
        // Its stop ends a wait for the broker too, so dropping it never waits out the retry
        // window; its waits are reported by the learner's own link.
        let watch = Watch {
            stop: Some(stop.clone()),
            say: None,
        };
        let mut link = Link::open_watched(url, LEARNER_RETRY, watch)?;
        let flag = stop.clone();
        let thread = std::thread::Builder::new()
            .name("broker-heartbeat".into())
            .spawn(move || {
                while !flag.is_requested() {
                    // A broker that stays away is reported by the learner's own calls.
                    let _ = link.call("renewing the heartbeat", |c| {
                        redis::cmd("SET")
                            .arg(&key)
                            .arg(1)
                            .arg("PX")
                            .arg(ALIVE_MS)
                            .query::<()>(c)
                    });
                    let _ = link.take_notes();
                    std::thread::sleep(HEARTBEAT / 4);
                }
            })
            .map_err(|e| BrokerError::Command {
                url: redact(url),
                what: "starting the heartbeat thread",
                reason: e.to_string(),
            })?;
        Ok(Pulse {
            stop,
            thread: Some(thread),
        })
    }
}

impl Drop for Pulse {
    fn drop(&mut self) {
        self.stop.request();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl LearnerBroker {
    /// Connects to `url` and publishes run `shape` as `description`; `cursor` continues a
    /// resumed run's stream.
    pub fn open(
        url: &str,
        shape: RunShape,
        description: RunDescription,
        cursor: Option<BrokerCursor>,
    ) -> Result<Self, BrokerError> {
        Self::open_watched(url, shape, description, cursor, Watch::default())
    }

    /// [`LearnerBroker::open`] with `watch` hearing about (and able to end) every wait for the
    /// broker, from this first connection on.
    pub fn open_watched(
        url: &str,
        shape: RunShape,
        description: RunDescription,
        cursor: Option<BrokerCursor>,
        watch: Watch,
    ) -> Result<Self, BrokerError> {
        let link = Link::open_watched(url, LEARNER_RETRY, watch)?;
        let pulse = Pulse::start(url, RunKeys::new(&shape.run).alive())?;
        let cursor = cursor.unwrap_or_else(|| BrokerCursor {
            run: shape.run.clone(),
            last_id: "0".into(),
            ..Default::default()
        });
        let mut broker = LearnerBroker {
            link,
            keys: RunKeys::new(&shape.run),
            shape,
            description,
            cursor,
            last_heartbeat: None,
            last_poll: None,
            last_limits: None,
            acting: HashMap::new(),
            last_acting_read: None,
            in_flight: InFlight::default(),
            notes: Vec::new(),
            dropped: 0,
            pulse,
        };
        broker.heartbeat()?;
        Ok(broker)
    }

    /// The run id.
    pub fn run(&self) -> &str {
        &self.shape.run
    }

    /// The URL, password hidden.
    pub fn url(&self) -> &str {
        self.link.url()
    }

    /// The cursor to checkpoint.
    pub fn cursor(&self) -> &BrokerCursor {
        &self.cursor
    }

    /// Episodes dropped so far (wrong run or shape, corrupt, duplicates).
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Messages for the run's log (connection lost or regained, dropped episodes).
    pub fn take_notes(&mut self) -> Vec<String> {
        let mut notes = self.link.take_notes();
        notes.append(&mut self.notes);
        notes
    }

    /// Republishes the run and renews the heartbeat if one is due; returns whether the broker
    /// has no policy for the run (a restarted broker): publish it again then.
    pub fn heartbeat_if_due(&mut self) -> Result<bool, BrokerError> {
        if self.last_heartbeat.is_some_and(|t| t.elapsed() < HEARTBEAT) {
            return Ok(false);
        }
        self.heartbeat()
    }

    fn heartbeat(&mut self) -> Result<bool, BrokerError> {
        let keys = self.keys.clone();
        let run = self.shape.run.clone();
        let fields = [
            (meta::PROTOCOL, PROTOCOL_VERSION.to_string()),
            (meta::CONFIG, self.description.config_toml.clone()),
            (meta::ACTOR, self.description.actor.to_json()),
            (meta::STATE, meta::RUNNING.to_string()),
        ];
        let max_actor = self.cursor.max_actor;
        let received = self.cursor.received_steps;
        let (next_actor, policy): (Option<u64>, u64) =
            self.link.call("publishing the run", |c| {
                let mut p = redis::pipe();
                p.atomic()
                    // Before the meta is written: a restarted broker has no meta and has lost
                    // `sent_steps`, which an actor that finished an episode meanwhile has
                    // already recreated with that episode's steps alone. The steps received
                    // before the restart are added to whatever it holds (a SET NX missed them,
                    // so actors ran ahead of the ratio: found by the broker fault test under
                    // load). A new run has no meta either and adds its 0 steps.
                    .cmd("EVAL")
                    .arg(RESTORE_SENT_STEPS)
                    .arg(2)
                    .arg(keys.meta())
                    .arg(keys.sent_steps())
                    .arg(received)
                    .ignore()
                    .hset_multiple(keys.meta(), &fields)
                    .ignore()
                    .cmd("SET")
                    .arg(keys.alive())
                    .arg(1)
                    .arg("PX")
                    .arg(ALIVE_MS)
                    .ignore()
                    .sadd(RUNS, &run)
                    .ignore()
                    .set(CURRENT_RUN, &run)
                    .ignore()
                    .cmd("SET")
                    .arg(keys.next_actor())
                    .arg(max_actor)
                    .arg("NX")
                    .ignore()
                    .get(keys.next_actor())
                    .exists(keys.policy());
                p.query(c)
            })?;
        self.cursor.max_actor = self.cursor.max_actor.max(next_actor.unwrap_or(0));
        self.last_heartbeat = Some(Instant::now());
        // The limits go out again with the next publish (a restarted broker has none).
        self.last_limits = None;
        Ok(policy == 0)
    }

    /// The remote steps acted and not yet taken in: episodes in progress and episodes in the
    /// stream, one snapshot (re-read at most every 5 ms, and after every [`LearnerBroker::poll`]
    /// that took entries: it must not count them twice). A progress report left unchanged for
    /// 30 s is a dead actor's: it is deleted and not counted.
    pub fn in_flight(&mut self) -> Result<InFlight, BrokerError> {
        if self
            .last_acting_read
            .is_some_and(|t| t.elapsed() < ACTING_POLL)
        {
            return Ok(self.in_flight);
        }
        self.last_acting_read = Some(Instant::now());
        let keys = self.keys.clone();
        let (reports, sent): (HashMap<String, u64>, Option<u64>) =
            self.link.call("reading the episodes in progress", |c| {
                // One snapshot: a send takes the report and adds to the counter atomically.
                redis::pipe()
                    .atomic()
                    .hgetall(keys.acting())
                    .get(keys.sent_steps())
                    .query(c)
            })?;
        let now = Instant::now();
        self.acting.retain(|actor, _| reports.contains_key(actor));
        let mut stale = Vec::new();
        let mut in_flight = InFlight {
            in_stream: sent.unwrap_or(0).saturating_sub(self.cursor.received_steps),
            ..InFlight::default()
        };
        for (actor, steps) in reports {
            let seen = self.acting.entry(actor.clone()).or_insert((steps, now));
            if seen.0 != steps {
                *seen = (steps, now);
            }
            if now.duration_since(seen.1) >= ACTING_STALE {
                stale.push(actor);
            } else {
                in_flight.acting += steps;
                in_flight.actors += 1;
            }
        }
        if !stale.is_empty() {
            let key = keys.acting();
            self.link.call("deleting dead actors' progress", |c| {
                redis::cmd("HDEL").arg(&key).arg(&stale).query::<()>(c)
            })?;
            for actor in &stale {
                self.acting.remove(actor);
            }
        }
        self.in_flight = in_flight;
        Ok(in_flight)
    }

    /// Publishes the rate limiter's state: the steps counted so far but those in the stream
    /// (local, remote taken in, remote in progress) with the remote steps taken in, and two
    /// bounds: an actor may start an episode while those steps plus the ones still in the
    /// stream (which it counts itself, fresh: a busy learner publishes late) are below
    /// `allowed`, and go on within one below `within`.
    pub fn publish_limits(
        &mut self,
        steps: u64,
        allowed: u64,
        within: u64,
    ) -> Result<(), BrokerError> {
        if self.last_limits == Some((steps, allowed, within)) {
            return Ok(());
        }
        let key = self.keys.limits();
        let remote = self.cursor.received_steps;
        self.link.call("publishing the rate limits", |c| {
            redis::cmd("HSET")
                .arg(&key)
                .arg("steps")
                .arg(steps)
                .arg("remote")
                .arg(remote)
                .arg("allowed")
                .arg(allowed)
                .arg("within")
                .arg(within)
                .query::<()>(c)
        })?;
        self.last_limits = Some((steps, allowed, within));
        Ok(())
    }

    /// Publishes `onnx`, the exported policy, as `version`.
    pub fn publish_policy(&mut self, version: u64, onnx: &[u8]) -> Result<(), BrokerError> {
        let blob = encode_policy(version, onnx);
        let key = self.keys.policy();
        self.link.call("publishing the policy", |c| {
            redis::cmd("HSET")
                .arg(&key)
                .arg("version")
                .arg(version)
                .arg("blob")
                .arg(&blob)
                .query::<()>(c)
        })
    }

    /// The episodes that arrived since the last poll (none if polled less than 20 ms ago).
    pub fn poll(&mut self) -> Result<Vec<Received>, BrokerError> {
        if self.last_poll.is_some_and(|t| t.elapsed() < POLL) {
            return Ok(Vec::new());
        }
        self.last_poll = Some(Instant::now());
        let key = self.keys.episodes();
        let from = self.cursor.last_id.clone();
        let reply: Option<StreamReadReply> = self.link.call("reading episodes", |c| {
            redis::cmd("XREAD")
                .arg("COUNT")
                .arg(READ_COUNT)
                .arg("STREAMS")
                .arg(&key)
                .arg(&from)
                .query(c)
        })?;
        let mut out = Vec::new();
        for entry in reply.into_iter().flat_map(|r| r.keys).flat_map(|k| k.ids) {
            self.cursor.last_id = entry.id.clone();
            // The steps in the stream changed: the next `in_flight` reads them again.
            self.last_acting_read = None;
            let bytes = match entry.map.get("e") {
                Some(Value::BulkString(b)) => b.as_slice(),
                _ => {
                    self.drop_entry(&entry.id, "no episode field");
                    continue;
                }
            };
            match decode_episode(&self.shape, bytes) {
                Ok((episode, info)) => {
                    let instance = format!("{:016x}", info.instance);
                    let last = self.cursor.seen.get(&instance).copied().unwrap_or(0);
                    if info.seq <= last {
                        // Its steps were counted as sent twice: count them as taken.
                        self.cursor.received_steps += episode.len() as u64;
                        self.drop_entry(
                            &entry.id,
                            &format!(
                                "actor {} sent episode {} again (a resend after a reconnect)",
                                info.actor, info.seq
                            ),
                        );
                        continue;
                    }
                    self.cursor.seen.insert(instance, info.seq);
                    self.cursor.received_steps += episode.len() as u64;
                    self.cursor.max_actor = self.cursor.max_actor.max(info.actor);
                    out.push(Received { episode, info });
                }
                Err(e) => self.drop_entry(&entry.id, &e.to_string()),
            }
        }
        Ok(out)
    }

    fn drop_entry(&mut self, id: &str, reason: &str) {
        self.dropped += 1;
        self.notes
            .push(format!("dropped broker message {id}: {reason}"));
    }

    /// Deletes the stream entries up to `cursor` (call after `cursor` was checkpointed: a
    /// resume never needs them again).
    pub fn trim_to(&mut self, cursor: &BrokerCursor) -> Result<(), BrokerError> {
        let key = self.keys.episodes();
        let id = cursor.last_id.clone();
        if id == "0" {
            return Ok(());
        }
        // MINID keeps entries ≥ id; the one at id is skipped by the next read anyway.
        self.link.call("trimming the episode stream", |c| {
            redis::cmd("XTRIM")
                .arg(&key)
                .arg("MINID")
                .arg(&id)
                .query::<u64>(c)
        })?;
        Ok(())
    }

    /// Marks the run finished: actors exit.
    pub fn finish(&mut self) -> Result<(), BrokerError> {
        self.pulse.stop.request();
        let key = self.keys.meta();
        self.link.call("marking the run finished", |c| {
            redis::cmd("HSET")
                .arg(&key)
                .arg(meta::STATE)
                .arg(meta::FINISHED)
                .query::<()>(c)
        })
    }
}
