//! `--actors N` (N > 1): the "Distributed" of D3rQ, as in D4PG. N actor threads, each an
//! [`acting::Actor`] with its own environment (and renderer) acting on the runtime's native
//! engine with the policy version the learner exports every `actor_sync_every` updates (one
//! compiled model shared by the threads), commit whole episodes to one shared replay; the learner (this
//! thread) keeps DrQ-v2's ratio — one update per `update_every_steps` agent steps counted over
//! all actors — and checkpoints; evaluations run beside it on a snapshot of the policy
//! ([`crate::train::background_eval`]). Actors that run ahead of the learner by more than
//! a small slack wait, so N actors buy frames/s where acting (physics, rendering) is the
//! bottleneck, and the ratio holds whatever N is.
//!
//! With `--broker URL`, actors on other machines (the `actor` binary, acting on the runtime with
//! each policy version the learner exports) feed the same loop through Redis
//! ([`crate::broker`]): they send whole episodes and report the steps of the one in progress
//! every few steps ([`crate::broker::pace`]); the learner counts those steps as it counts local
//! actors', so it updates while remote episodes are acted and holds every actor within a
//! report or two of the ratio; updates wait for data as with local actors. The learner takes
//! both kinds' episodes through one interface ([`crate::train::episode_source`]).
//!
//! A stop request ([`crate::train::stop`]) ends the learner's loop at its next turn; the local
//! actors end at their next step and hand back their episodes in progress, which go into the
//! replay cut short before the checkpoint. Remote actors wait for the resumed learner.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{self, Sender};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use acting::{Actor, Exploration};

use crate::broker::link::Watch;
use crate::broker::pace::{self, InFlight};
use crate::broker::{run_description, BrokerError, LearnerBroker, RunShape};
use crate::config::Config;
use crate::env::make_actor_env;
use crate::export::PolicyVersions;
use crate::replay::{Episode, SharedReplay};
use crate::rng::Rng;
use crate::train::background_eval::BackgroundEval;
use crate::train::episode_source::{
    take_episodes, ActorMessage, Arrival, EpisodeSource, LocalEpisodes,
};
use crate::train::error::TrainError;
use crate::train::loop_end::LoopEnd;
use crate::train::ratio_gate::RatioGate;
use crate::train::session::Session;
use crate::train::stop::StopRequest;

/// The policy version the learner published last, compiled once for the runtime's native
/// engine; each actor thread makes its own `runtime::Policy` of it.
struct Board {
    version: AtomicU64,
    model: Mutex<Option<Arc<runtime::PolicyModel>>>,
}

/// What actors and the learner share.
struct Shared {
    replay: SharedReplay,
    /// Agent steps started, over all actors.
    steps: AtomicU64,
    /// Steps the actors may start before waiting for the learner (until it can update: the
    /// seed steps, or after a resume what the replay still lacks).
    allowed: AtomicU64,
    stop: AtomicBool,
    board: Board,
}

struct ActorSetup {
    index: usize,
    config: Config,
    exploration: Exploration,
    rng: Rng,
    first_seed: u32,
    train_steps: u64,
}

/// Acts until the run stops; returns the episode in progress then (for a stop request: see
/// [`run`]).
fn actor_loop(
    setup: ActorSetup,
    shared: Arc<Shared>,
    tx: Sender<ActorMessage>,
) -> Result<Episode, TrainError> {
    let env = make_actor_env(&setup.config)?;
    let mut actor = Actor::new(env, setup.exploration, setup.rng);
    let mut version = u64::MAX;
    actor.reset(Some(setup.first_seed))?;
    let mut started = Instant::now();
    while !shared.stop.load(Ordering::Relaxed) {
        // Keep the ratio: wait while the learner is behind.
        if shared.steps.load(Ordering::Relaxed) >= shared.allowed.load(Ordering::Relaxed) {
            std::thread::sleep(Duration::from_micros(200));
            continue;
        }
        let v = shared.board.version.load(Ordering::Acquire);
        if v != version {
            let model = shared.board.model.lock().ok().and_then(|m| m.clone());
            if let Some(model) = model {
                actor.set_policy(model.policy()?, v)?;
                version = v;
            }
        }
        let step = shared.steps.fetch_add(1, Ordering::Relaxed);
        if step >= setup.train_steps {
            break;
        }
        if actor.step(step)?.last {
            shared.replay.write()?.add_episode(actor.episode())?;
            let report = Arrival {
                episode_return: actor.episode_return(),
                length: actor.episode().len() as u64,
                seconds: started.elapsed().as_secs_f64(),
                actor: format!("local-{}", setup.index),
                rng: Some((setup.index, actor.rng().clone())),
                taken_at: 0, // the learner's count when it takes the episode in
            };
            if tx.send(ActorMessage::Episode(report)).is_err() {
                break; // the learner is gone
            }
            actor.reset(None)?;
            started = Instant::now();
        }
    }
    Ok(actor.episode().clone())
}

/// The actor threads, asked to stop and joined however the learner's loop ends, an early
/// error included (a thread still acting while the process exits crashed in the libraries'
/// global destructors).
struct ActorThreads {
    shared: Arc<Shared>,
    handles: Vec<JoinHandle<Option<Episode>>>,
}

impl ActorThreads {
    /// Stops and joins them; returns the episodes in progress of those that ended well.
    fn join(mut self) -> Vec<Episode> {
        self.stop_and_join()
    }

    fn stop_and_join(&mut self) -> Vec<Episode> {
        self.shared.stop.store(true, Ordering::Relaxed);
        self.handles
            .drain(..)
            .filter_map(|h| h.join().ok().flatten())
            .collect()
    }
}

impl Drop for ActorThreads {
    fn drop(&mut self) {
        self.stop_and_join();
    }
}

/// The learner's policy versions: each exported once (the ONNX `trainer export` writes for
/// those weights), then compiled for the local actors and published to the remote ones.
struct Versions {
    exporter: PolicyVersions,
    task: String,
    checked: bool,
    onnx: Vec<u8>,
}

impl Versions {
    fn new(s: &Session) -> Result<Versions, TrainError> {
        let mut versions = Versions {
            exporter: PolicyVersions::new(s.config(), s.layout())?,
            task: s.config().task.clone(),
            checked: false,
            onnx: Vec::new(),
        };
        versions.export(s)?;
        Ok(versions)
    }

    /// Exports the learner's policy now.
    fn export(&mut self, s: &Session) -> Result<(), TrainError> {
        let weights = s.agent().policy.host_weights()?;
        self.onnx = self.exporter.onnx(&weights, s.frame())?;
        Ok(())
    }

    /// The last export compiled for the native engine.
    fn compile(&mut self) -> Result<Arc<runtime::PolicyModel>, TrainError> {
        let opts = runtime::LoadOptions {
            // The graph is the same for every version: checked against tract once.
            verify: !self.checked,
            ..runtime::LoadOptions::for_task(self.task.clone())
        };
        let name = std::path::Path::new("the learner's policy");
        let model = runtime::PolicyModel::load_bytes(&self.onnx, name, &opts)?;
        self.checked = true;
        Ok(model)
    }
}

/// Exports the learner's policy as a new version and hands it to the local actors (the board)
/// and the remote ones (the broker).
fn publish(
    s: &Session,
    versions: &mut Versions,
    shared: &Shared,
    remote: Option<&mut Remote>,
) -> Result<(), TrainError> {
    versions.export(s)?;
    if s.config().actors > 0 {
        let model = versions.compile()?;
        if let Ok(mut m) = shared.board.model.lock() {
            *m = Some(model);
        }
        shared.board.version.fetch_add(1, Ordering::Release);
    }
    if let Some(r) = remote {
        r.version = policy_version(s);
        r.broker.publish_policy(r.version, &versions.onnx)?;
    }
    Ok(())
}

/// The learner's end of the broker and what it has taken in.
struct Remote {
    broker: LearnerBroker,
    /// Version of the policy last published ([`policy_version`]).
    version: u64,
    /// The remote actors' episodes in progress, as last read.
    in_flight: InFlight,
    episodes: u64,
    ingest_seconds: f64,
}

/// A version for the policy published now: the update count plus one, and the resume count
/// above bit 40, so a resumed learner never reuses a number its previous life published.
fn policy_version(s: &Session) -> u64 {
    (u64::from(s.counters().resumes) << 40) | (s.counters().updates + 1)
}

/// The run's id on the broker: `task/stamp_sSEED`, its directory's last two components.
fn broker_run_id(s: &Session) -> String {
    let name = |p: Option<&std::path::Path>| {
        p.and_then(|p| p.file_name())
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default()
    };
    format!("{}/{}", name(s.dir().parent()), name(Some(s.dir())))
}

fn open_remote(
    s: &mut Session,
    url: &str,
    stop: &StopRequest,
    versions: &Versions,
) -> Result<Remote, TrainError> {
    let shape = RunShape {
        run: s
            .broker_cursor()
            .map(|c| c.run.clone())
            .unwrap_or_else(|| broker_run_id(s)),
        task: s.config().task.clone(),
        layout: s.layout(),
        action_dim: s.agent().spec().action_dim as usize,
    };
    // Every wait for the broker says so as it happens, and a stop request ends it.
    let watch = Watch {
        stop: Some(stop.clone()),
        say: Some(s.progress().notes()),
    };
    let description = run_description(s.config())?;
    let broker =
        LearnerBroker::open_watched(url, shape, description, s.broker_cursor().cloned(), watch)?;
    s.progress().note(&format!(
        "broker {}: run {} — on other machines, `actor --broker {}` joins it",
        broker.url(),
        broker.run(),
        broker.url()
    ));
    let mut remote = Remote {
        broker,
        version: policy_version(s),
        in_flight: InFlight::default(),
        episodes: 0,
        ingest_seconds: 0.0,
    };
    remote
        .broker
        .publish_policy(remote.version, &versions.onnx)?;
    Ok(remote)
}

impl Remote {
    /// Renews the heartbeat when due, republishing the policy to a broker that lost it.
    fn keep_alive(&mut self, versions: &Versions) -> Result<(), TrainError> {
        if self.broker.heartbeat_if_due()? {
            self.broker.publish_policy(self.version, &versions.onnx)?;
        }
        Ok(())
    }
}

/// The remote actors' episodes: read from the broker's stream and put into the replay here.
impl EpisodeSource for Remote {
    fn take(&mut self, s: &mut Session, steps: &AtomicU64) -> Result<Vec<Arrival>, TrainError> {
        let started = Instant::now();
        let mut arrived = Vec::new();
        for r in self.broker.poll()? {
            s.replay().write()?.add_episode(&r.episode)?;
            let length = r.episode.len() as u64;
            let taken_at = steps.fetch_add(length, Ordering::Relaxed) + length;
            self.episodes += 1;
            arrived.push(Arrival {
                episode_return: r.info.episode_return,
                length,
                seconds: r.info.seconds,
                actor: format!("remote-{}", r.info.actor),
                rng: None,
                taken_at,
            });
        }
        self.ingest_seconds += started.elapsed().as_secs_f64();
        // The session checkpoints the cursor with the replay and counters it matches; copied
        // only when it moved (every checkpoint, the regular ones and those after a failure,
        // sees it).
        let cursor = self.broker.cursor();
        let moved = s
            .broker_cursor()
            .is_none_or(|c| c.last_id != cursor.last_id || c.max_actor != cursor.max_actor);
        if moved {
            s.set_broker_cursor(cursor.clone());
        }
        // The remote steps not yet taken in: episodes in the stream and in progress.
        self.in_flight = self.broker.in_flight()?;
        for note in self.broker.take_notes() {
            s.progress().note(&note);
        }
        Ok(arrived)
    }

    fn in_flight(&self) -> InFlight {
        self.in_flight
    }
}

/// Runs N local actors (and, with a broker, the remote ones) and the learner until
/// `train_frames`, or until `stop` is requested (then: a checkpoint, the episodes in progress
/// cut short into the replay, and [`TrainError::Stopped`]: [`LoopEnd`]).
pub fn run(
    s: &mut Session,
    broker_url: Option<&str>,
    stop: &StopRequest,
) -> Result<(), TrainError> {
    let mut versions = Versions::new(s)?;
    let first_model = match s.config().actors {
        0 => None,
        _ => Some(versions.compile()?),
    };
    let shared = Arc::new(Shared {
        replay: s.replay().clone(),
        steps: AtomicU64::new(s.counters().global_step),
        allowed: AtomicU64::new(0), // set by the learner's loop before actors may act
        stop: AtomicBool::new(false),
        board: Board {
            version: AtomicU64::new(0),
            model: Mutex::new(first_model),
        },
    });
    let seed_steps = s.config().seed_steps();
    let train_steps = s.config().train_steps();
    let every = s.config().update_every_steps;
    let (tx, rx) = mpsc::channel();
    let mut local = LocalEpisodes::new(rx);
    let mut cpu_spec = *s.agent().spec();
    cpu_spec.channels_last = false; // single observations: NCHW is as fast and simpler

    // Evaluations run beside training, on a CPU copy of the policy.
    let mut background = BackgroundEval::start(s.config(), cpu_spec, s.config().save_gif)?;
    // The broker first: an error here returns before any actor thread exists (a thread still
    // loading its env while the process exits crashed in the libraries' global destructors).
    let mut remote = match broker_url {
        Some(url) => match open_remote(s, url, stop, &versions) {
            Ok(r) => Some(r),
            Err(e) => {
                if let TrainError::Broker(BrokerError::Interrupted { .. }) = e {
                    // Before the loop: nothing new to checkpoint; a resumed run keeps its own.
                    return Err(TrainError::StoppedWaiting {
                        message: e.to_string(),
                        dir: s.dir().to_path_buf(),
                        checkpointed: s.dir().join(crate::checkpoint::CHECKPOINT_FILE).exists(),
                    });
                }
                return Err(e);
            }
        },
        None => None,
    };
    let mut threads = ActorThreads {
        shared: Arc::clone(&shared),
        handles: Vec::new(),
    };
    for index in 0..s.config().actors {
        let setup = ActorSetup {
            index,
            config: s.config().clone(),
            exploration: Exploration {
                schedule: s.schedule(),
                seed_steps,
            },
            rng: s.actor_rng(index).clone(),
            first_seed: s.episode_seed(index as u64, s.counters().global_episode),
            train_steps,
        };
        let for_actor = Arc::clone(&shared);
        let tx = tx.clone();
        let handle = std::thread::Builder::new()
            .name(format!("actor-{index}"))
            .spawn(move || match actor_loop(setup, for_actor, tx.clone()) {
                Ok(in_progress) => Some(in_progress),
                Err(e) => {
                    let _ = tx.send(ActorMessage::Failed(index, e.to_string()));
                    None
                }
            })
            .map_err(|e| TrainError::Actor {
                actor: index,
                message: format!("cannot start its thread: {e}"),
            });
        // On an error the threads started are stopped and joined (`ActorThreads`' drop).
        threads.handles.push(handle?);
    }
    drop(tx);
    let prefetcher = s.prefetcher();
    let loop_started = Instant::now();
    // Ok(true): stopped on request.
    let result = (|| -> Result<bool, TrainError> {
        let mut since_publish = 0u64;
        let needed = seed_steps.max(s.config().nstep as u64 + 1);
        // Steps the actors may run beyond the learner's ratio before waiting.
        let slack = every * s.config().actors as u64;
        let mut gate = RatioGate::new(every, slack, seed_steps, needed);
        loop {
            if stop.is_requested() {
                return Ok(true);
            }
            take_episodes(s, &mut local, &shared.steps)?;
            if let Some(r) = remote.as_mut() {
                r.keep_alive(&versions)?;
                take_episodes(s, r, &shared.steps)?;
            }
            let steps = shared.steps.load(Ordering::Relaxed).min(train_steps);
            s.set_steps(steps);
            s.progress().set_frame(s.frame());
            if let Some(done) = background.poll()? {
                s.log_evaluation(done.point, done.result)?;
            }
            if !background.in_flight() && s.eval_due_crossing() {
                s.start_background_eval(&mut background)?;
            }
            if s.checkpoint_if_due()? {
                if let (Some(r), Some(cursor)) = (remote.as_mut(), s.broker_cursor()) {
                    r.broker.trim_to(cursor)?;
                }
            }
            if steps >= train_steps {
                // The run's last steps get their updates too, as in DrQ-v2's loop: once all of
                // them are counted the actors finish their episodes without waiting (a dead
                // actor's stale report can count some early), and those episodes would
                // otherwise end the run unlearned (the broker fault test saw 2611 of 3500).
                while gate.turn(train_steps, 0, || 0).update {
                    if stop.is_requested() {
                        return Ok(true);
                    }
                    s.update(&prefetcher)?;
                    gate.updated();
                }
                break;
            }
            let in_flight = remote.as_ref().map_or(local.in_flight(), |r| r.in_flight());
            // The steps the ratio counts: those taken in, and the remote ones not yet (episodes
            // in the stream and in progress; a dead actor's until its report goes stale).
            let counted = shared.steps.load(Ordering::Relaxed) + in_flight.steps();
            let turn = gate.turn(counted.min(train_steps), in_flight.steps(), || {
                s.replay().read().map(|r| r.steps_added()).unwrap_or(0)
            });
            shared.allowed.store(turn.allowed, Ordering::Relaxed);
            if let Some(r) = remote.as_mut() {
                let allowed = turn.allowed.saturating_add(pace::lead(in_flight.actors));
                // In the seed phase, and once the run's steps are all counted, remote actors
                // finish the episodes they are in without waiting (the learner waits for them).
                let within = if !gate.started() || counted >= train_steps {
                    u64::MAX
                } else {
                    allowed
                };
                // The actors add the stream's steps themselves, fresher than this read.
                let published = counted - in_flight.in_stream;
                r.broker.publish_limits(published, allowed, within)?;
            }
            if turn.update {
                s.update(&prefetcher)?;
                shared.allowed.store(gate.updated(), Ordering::Relaxed);
                since_publish += 1;
                if since_publish >= s.config().actor_sync_every {
                    publish(s, &mut versions, &shared, remote.as_mut())?;
                    since_publish = 0;
                }
            } else {
                std::thread::sleep(Duration::from_micros(500));
            }
        }
        Ok(false)
    })();
    let in_progress = threads.join();
    // A stop request that ended a wait for the broker is a stop like any other.
    let result = match result {
        Err(TrainError::Broker(BrokerError::Interrupted { .. })) => Ok(true),
        other => other,
    };
    let (end, final_eval) = match result {
        // The broker stayed unreachable, an evaluation or an actor's env failed: the learner
        // and the replay of whole episodes are intact, so keep them and say how to resume.
        Err(e @ (TrainError::Broker(_) | TrainError::Evaluation(_) | TrainError::Actor { .. })) => {
            s.set_steps(shared.steps.load(Ordering::Relaxed));
            (LoopEnd::Kept(e), Ok(()))
        }
        Err(e) => return Err(e),
        Ok(true) => {
            wind_down(s, &mut local, &shared, background)?;
            let broker = remote.is_some();
            let cut = in_progress;
            (LoopEnd::Stopped { cut, broker }, Ok(()))
        }
        Ok(false) => {
            take_episodes(s, &mut local, &shared.steps)?;
            s.set_steps(shared.steps.load(Ordering::Relaxed));
            let final_eval = s.final_background_eval(&mut background);
            background.finish();
            // The weights are checkpointed whether or not their evaluation could run.
            (LoopEnd::Finished, final_eval)
        }
    };
    let result = end.checkpoint(s);
    if let Some(r) = remote.as_mut() {
        after_checkpoint(s, r, &result, loop_started.elapsed().as_secs_f64())?;
    }
    result?;
    final_eval
}

/// Winds a run asked to stop down, its actors joined: logs the episodes they finished, waits
/// for an evaluation in flight and logs it (the checkpoint is [`LoopEnd`]'s, with the episodes
/// in progress).
fn wind_down(
    s: &mut Session,
    local: &mut LocalEpisodes,
    shared: &Shared,
    mut background: BackgroundEval,
) -> Result<(), TrainError> {
    take_episodes(s, local, &shared.steps)?;
    let train_steps = s.config().train_steps();
    s.set_steps(shared.steps.load(Ordering::Relaxed).min(train_steps));
    if background.in_flight() {
        s.progress()
            .note("waiting for the evaluation in flight to finish");
    }
    match background.wait() {
        Ok(Some(done)) => s.log_evaluation(done.point, done.result)?,
        Ok(None) => {}
        // The weights are checkpointed all the same; the resumed run evaluates at once.
        Err(e) => s.progress().note(&format!("warning: {e}")),
    }
    background.finish();
    Ok(())
}

/// The broker after the run's last checkpoint (its `result`): a finished run is marked so (its
/// actors exit) and the learner's share of it reported; a stopped run's stream is trimmed to
/// the checkpoint (the broker may be what the stop ended a wait for: the checkpoint is what
/// matters, and a resumed learner trims the stream itself).
fn after_checkpoint(
    s: &Session,
    r: &mut Remote,
    result: &Result<(), TrainError>,
    wall: f64,
) -> Result<(), TrainError> {
    match result {
        Ok(()) => {
            r.broker.finish()?;
            s.progress().note(&format!(
                "broker: {} episodes from remote actors, {} messages dropped; the learner spent \
                 {:.1} s on them ({:.1} % of its wall time, {:.1} ms per episode: reads, checks, \
                 replay inserts, logs)",
                r.episodes,
                r.broker.dropped(),
                r.ingest_seconds,
                100.0 * r.ingest_seconds / wall.max(1e-9),
                1e3 * r.ingest_seconds / r.episodes.max(1) as f64
            ));
        }
        Err(TrainError::Stopped { .. }) => {
            if let Some(cursor) = s.broker_cursor() {
                if let Err(e) = r.broker.trim_to(cursor) {
                    s.progress()
                        .note(&format!("note: the broker's stream was not trimmed: {e}"));
                }
            }
        }
        Err(_) => {}
    }
    Ok(())
}
