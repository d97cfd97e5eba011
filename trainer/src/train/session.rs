//! What a run holds whatever its actor layout: the run directory and its logs, the agent, the
//! replay, counters and RNG states, checkpointing, evaluation and the progress bar.

use std::path::{Path, PathBuf};
use std::sync::{Arc, RwLock};
use std::time::Instant;

use tch::Device;

use crate::agent::{Agent, AgentSpec, Batch, UpdateValues};
use crate::checkpoint::{self, Counters, TrainState, CHECKPOINT_FILE};
use crate::config::{Config, ObsMode};
use crate::csv_log::{CsvLog, Row};
use crate::device;
use crate::env::AgentEnv;
use crate::plot::{write_curve, Curve};
use crate::replay::{ObsLayout, Prefetcher, Replay, REPLAY_FILE};
use crate::rng::Rng;
use crate::run_dir::{self, Versions, CURVE_PNG, EVAL_CSV, EVAL_GIF, TRAIN_CSV};
use crate::schedule::Schedule;
use crate::train::error::TrainError;
use crate::train::eval::evaluate;
use crate::train::progress::Progress;

/// Running means of update statistics between two log rows.
#[derive(Debug, Default, Clone)]
pub struct MetricsAcc {
    sum: UpdateValues,
    count: u64,
}

impl MetricsAcc {
    /// Adds one update's values.
    pub fn add(&mut self, v: UpdateValues) {
        self.sum.critic_loss += v.critic_loss;
        self.sum.actor_loss += v.actor_loss;
        self.sum.q_mean += v.q_mean;
        self.count += 1;
    }

    /// The means (`None` without updates), then resets.
    pub fn take(&mut self) -> (Option<f64>, Option<f64>, Option<f64>) {
        let out = if self.count == 0 {
            (None, None, None)
        } else {
            let n = self.count as f64;
            (
                Some(self.sum.critic_loss / n),
                Some(self.sum.actor_loss / n),
                Some(self.sum.q_mean / n),
            )
        };
        *self = Self::default();
        out
    }
}

/// Bytes of memory the kernel says are available.
fn mem_available() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// A training run in progress.
pub struct Session {
    /// The resolved configuration.
    pub config: Config,
    /// The run directory.
    pub dir: PathBuf,
    /// The learner's device.
    pub device: Device,
    /// The learner's agent.
    pub agent: Agent,
    /// The replay, shared with the sampler thread and actors.
    pub replay: Arc<RwLock<Replay>>,
    /// Counters.
    pub counters: Counters,
    /// The sampler's RNG state after the last batch used.
    pub sampler_rng: Rng,
    /// Actor RNG states.
    pub actor_rngs: Vec<Rng>,
    /// σ schedule.
    pub schedule: Schedule,
    /// Progress bar.
    pub progress: Progress,
    /// Update statistics since the last training row.
    pub metrics: MetricsAcc,
    /// With remote actors: the learner's place in the broker's episode stream, checkpointed.
    pub broker_cursor: Option<crate::broker::BrokerCursor>,
    last_eval_frame: Option<u64>,
    last_ckpt_frame: u64,
    train_log: CsvLog,
    eval_log: CsvLog,
    eval_points: Vec<(u64, f64)>,
    train_points: Vec<(u64, f64)>,
    started: Instant,
    wall_base: f64,
    last_eval_time: Instant,
    last_eval_frame_counted: u64,
    resumed: bool,
    layout: ObsLayout,
    versions: Versions,
    gif_writer: Option<std::thread::JoinHandle<()>>,
    eval_seconds: f64,
}

impl Session {
    /// Opens a new run (`resume` = None) or continues the run in `resume`. `probe` is an
    /// environment of the task, used for its shapes.
    pub fn open(
        mut config: Config,
        resume: Option<&Path>,
        probe: &dyn AgentEnv,
        show_progress: bool,
    ) -> Result<Session, TrainError> {
        device::set_threads(config.threads);
        let device = device::select_device(config.device)?;
        // The run records the precisions it really used.
        config.precision = config.precision.resolve(device);
        config.mlp_precision = config.mlp_precision.resolve(device);
        let schedule = config.schedule()?;
        let spec = AgentSpec::from_config(&config, probe.obs_shape(), probe.action_dim());
        tch::manual_seed(config.seed as i64);
        let mut agent = Agent::new(spec, device);
        let layout = probe.replay_layout();
        let versions = Versions::current();

        let (dir, ckpt) = match resume {
            None => (run_dir::create(&config)?, None),
            Some(dir) => {
                let path = dir.join(CHECKPOINT_FILE);
                if !path.exists() {
                    return Err(TrainError::Resume {
                        path: dir.to_path_buf(),
                        reason: format!(
                            "no {CHECKPOINT_FILE} in it (the run stopped before its first checkpoint, \
                             or this is not a run directory); start a new run instead"
                        ),
                    });
                }
                let ckpt = checkpoint::load(&path)?;
                agent.load_state(|n| ckpt.tensor(n))?;
                run_dir::write_config(dir, &config)?;
                (dir.to_path_buf(), Some(ckpt))
            }
        };

        let mut counters = Counters::default();
        let mut sampler_rng = Rng::for_stream(config.seed, 1 << 20);
        let mut actor_rngs: Vec<Rng> = (0..config.actors as u64)
            .map(|i| Rng::for_stream(config.seed, i))
            .collect();
        let mut last_eval_frame = None;
        let mut replay = None;
        if let Some(ckpt) = &ckpt {
            counters = ckpt.state.counters.clone();
            counters.resumes += 1;
            sampler_rng = ckpt.state.sampler_rng.clone();
            for (dst, src) in actor_rngs.iter_mut().zip(&ckpt.state.actor_rngs) {
                *dst = src.clone();
            }
            last_eval_frame = ckpt.state.last_eval_frame;
            let frame = counters.global_step * config.action_repeat as u64;
            // Rows logged after the checkpoint are re-done by the resumed run. An evaluation
            // logged after the checkpoint but at its frame is re-done too, hence its own bound.
            CsvLog::truncate_after(&dir.join(TRAIN_CSV), Some(frame))?;
            CsvLog::truncate_after(&dir.join(EVAL_CSV), last_eval_frame)?;
            let saved = dir.join(REPLAY_FILE);
            if ckpt.state.has_replay && saved.exists() {
                replay = Some(Replay::load(
                    &saved,
                    layout,
                    probe.action_dim(),
                    config.replay_capacity,
                )?);
            }
        }
        let resumed_replay = replay.is_some();
        let replay = match replay {
            Some(r) => r,
            None => {
                let bytes_per = Replay::bytes_per_slot(layout, probe.action_dim());
                let fill = (config.replay_capacity as u64).min(config.train_steps() + 1000);
                let needed = fill * bytes_per as u64;
                if let Some(avail) = mem_available() {
                    if needed as f64 > 0.9 * avail as f64 {
                        return Err(TrainError::ReplayTooLarge {
                            needed_gb: needed as f64 / 1e9,
                            available_gb: avail as f64 / 1e9,
                            transitions: fill,
                            bytes_per,
                            suggest: (0.7 * avail as f64 / bytes_per as f64) as u64,
                        });
                    }
                }
                Replay::new(
                    layout,
                    probe.action_dim(),
                    config.replay_capacity,
                    config.nstep,
                    config.discount as f32,
                )
            }
        };
        let frame = counters.global_step * config.action_repeat as u64;
        let progress = Progress::new(config.train_frames, frame, show_progress);
        let bytes_per = Replay::bytes_per_slot(layout, probe.action_dim());
        let fill = (config.replay_capacity as u64).min(config.train_steps() + 1000);
        progress.note(&format!(
            "run {}\n  {} {:?} obs, {:?} critic, encoder {:?}{}, MLPs {:?}; {} on {}; replay \
             capacity {} × {} B = {:.2} GB (this run fills {:.2} GB{})",
            dir.display(),
            config.task,
            config.obs,
            config.critic,
            config.precision,
            if config.channels_last {
                " channels-last"
            } else {
                ""
            },
            config.mlp_precision,
            if config.actors == 1 {
                "1 actor (synchronous)".to_string()
            } else if config.actors == 0 {
                "no local actors (remote ones through the broker)".to_string()
            } else {
                format!("{} actors", config.actors)
            },
            device::describe(device),
            config.replay_capacity,
            bytes_per,
            config.replay_capacity as f64 * bytes_per as f64 / 1e9,
            fill as f64 * bytes_per as f64 / 1e9,
            if resumed_replay {
                ", restored from replay.d3rq"
            } else {
                ""
            }
        ));
        if let Some(ckpt) = &ckpt {
            progress.note(&format!(
                "resumed at frame {frame} (step {}, {} updates){}",
                counters.global_step,
                counters.updates,
                if ckpt.state.has_replay && !resumed_replay {
                    "; replay.d3rq missing, the replay is rebuilt"
                } else if resumed_replay {
                    ""
                } else {
                    "; the replay is rebuilt from new experience before updates continue"
                }
            ));
        }
        run_dir::write_run_info(&dir, &device::describe(device), counters.resumes, &versions)?;
        let train_log = CsvLog::open(&dir.join(TRAIN_CSV))?;
        let eval_log = CsvLog::open(&dir.join(EVAL_CSV))?;
        let eval_points = CsvLog::read_returns(&dir.join(EVAL_CSV));
        let train_points = CsvLog::read_returns(&dir.join(TRAIN_CSV));
        let wall_base = counters.wall_seconds;
        let broker_cursor = ckpt.as_ref().and_then(|c| c.state.broker.clone());
        Ok(Session {
            broker_cursor,
            last_ckpt_frame: frame,
            resumed: ckpt.is_some(),
            config,
            dir,
            device,
            agent,
            replay: Arc::new(RwLock::new(replay)),
            counters,
            sampler_rng,
            actor_rngs,
            schedule,
            progress,
            metrics: MetricsAcc::default(),
            last_eval_frame,
            train_log,
            eval_log,
            eval_points,
            train_points,
            started: Instant::now(),
            wall_base,
            last_eval_time: Instant::now(),
            last_eval_frame_counted: frame,
            layout,
            versions,
            gif_writer: None,
            eval_seconds: 0.0,
        })
    }

    /// Frames so far.
    pub fn frame(&self) -> u64 {
        self.counters.global_step * self.config.action_repeat as u64
    }

    /// Training wall time so far (over resumes).
    pub fn wall(&self) -> f64 {
        self.wall_base + self.started.elapsed().as_secs_f64()
    }

    /// The replay's layout.
    pub fn layout(&self) -> ObsLayout {
        self.layout
    }

    /// Versions of this build.
    pub fn versions(&self) -> &Versions {
        &self.versions
    }

    /// The seed for the first reset of env stream `stream` (0.. actors, `EVAL_STREAM` for the
    /// evaluation env): DrQ-v2's seed on a fresh run; after a resume a seed derived from the
    /// resume count (the task generators' states are not checkpointed).
    pub fn env_seed(&self, stream: u64) -> u32 {
        let base = if stream == EVAL_STREAM { 0 } else { stream };
        if !self.resumed {
            return (self.config.seed + base) as u32;
        }
        let mut r = Rng::for_stream(
            self.config.seed ^ (u64::from(self.counters.resumes) << 40),
            stream,
        );
        r.next_u64() as u32
    }

    /// Whether the learner may update at agent step `step`: after the seed steps, on every
    /// `update_every_steps`-th step, once the replay holds the seed steps' worth of transitions
    /// (after a resume without a saved replay, fresh ones).
    pub fn update_due(&self, step: u64, replay_steps: u64) -> bool {
        let seed = self.config.seed_steps();
        step >= seed
            && step.is_multiple_of(self.config.update_every_steps)
            && replay_steps >= seed.max(self.config.nstep as u64 + 1)
    }

    /// Starts the sampler thread for this run.
    pub fn prefetcher(&self) -> Prefetcher<Batch> {
        let device = self.device;
        let channels_last = self.config.channels_last;
        Prefetcher::spawn(
            Arc::clone(&self.replay),
            self.config.batch_size,
            self.config.obs == ObsMode::Pixels,
            self.sampler_rng.clone(),
            self.config.prefetch_batches,
            move |host| Batch::from_host(&host, device, channels_last),
        )
    }

    /// One learner update with a prepared batch.
    pub fn update(&mut self, prefetcher: &Prefetcher<Batch>) -> Result<(), TrainError> {
        let prepared = prefetcher.next()?;
        let std = self.schedule.value(self.counters.global_step);
        let stats = self.agent.update(&prepared.item, std)?;
        self.sampler_rng = prepared.rng_after;
        self.counters.updates += 1;
        self.metrics.add(stats.values()?);
        Ok(())
    }

    /// Logs a finished training episode collected by `actor` (`local-K`, `remote-K`).
    pub fn log_episode(
        &mut self,
        ret: f64,
        length: u64,
        fps: f64,
        actor: &str,
    ) -> Result<(), TrainError> {
        let (critic_loss, actor_loss, mean_q) = self.metrics.take();
        let frame = self.frame();
        let row = Row {
            frame,
            step: self.counters.global_step,
            episode: self.counters.global_episode,
            episode_return: ret,
            episode_length: length as f64,
            return_std: None,
            fps,
            critic_loss,
            actor_loss,
            mean_q,
            stddev: self.schedule.value(self.counters.global_step),
            updates: self.counters.updates,
            wall_s: self.wall(),
            actor: actor.to_string(),
        };
        self.train_log.write(&row)?;
        self.train_points.push((frame, ret));
        self.progress.episode(frame, ret, fps);
        Ok(())
    }

    /// Whether an evaluation is due at the current step (DrQ-v2: every `eval_every_frames`,
    /// from frame 0; never twice at one frame).
    pub fn eval_due(&self) -> bool {
        let every = (self.config.eval_every_frames / self.config.action_repeat as u64).max(1);
        self.counters.global_step.is_multiple_of(every)
            && self.last_eval_frame != Some(self.frame())
    }

    /// Whether an evaluation is due when steps advance in jumps (distributed actors): the
    /// frame count crossed a multiple of `eval_every_frames` since the last evaluation.
    pub fn eval_due_crossing(&self) -> bool {
        let every = self.config.eval_every_frames.max(1);
        match self.last_eval_frame {
            None => true,
            Some(last) => self.frame() / every > last / every,
        }
    }

    /// Evaluates the current policy on `env`, logs it, redraws the curve and the GIF.
    pub fn evaluate(
        &mut self,
        env: &mut dyn AgentEnv,
        first_seed: Option<u32>,
    ) -> Result<(), TrainError> {
        let eval_start = Instant::now();
        let mut result = evaluate(
            &self.agent.policy,
            env,
            self.config.eval_episodes,
            first_seed,
            self.config.save_gif,
        )?;
        if let Some(recording) = result.recording.take() {
            // GIF encoding (NeuQuant) takes seconds: a background thread does it, one at a time.
            self.join_gif_writer();
            let path = self.dir.join(EVAL_GIF);
            self.gif_writer = std::thread::Builder::new()
                .name("gif-writer".into())
                .spawn(move || {
                    // A GIF that cannot be written is not worth stopping training for.
                    if let Err(e) = recording.save(&path) {
                        eprintln!("warning: {e}");
                    }
                })
                .ok();
        }
        self.eval_seconds += eval_start.elapsed().as_secs_f64();
        let frame = self.frame();
        let fps = (frame - self.last_eval_frame_counted.min(frame)) as f64
            / self.last_eval_time.elapsed().as_secs_f64().max(1e-9);
        self.last_eval_time = Instant::now();
        self.last_eval_frame_counted = frame;
        let row = Row {
            frame,
            step: self.counters.global_step,
            episode: self.counters.global_episode,
            episode_return: result.mean,
            episode_length: result.mean_length,
            return_std: Some(result.std),
            fps,
            critic_loss: None,
            actor_loss: None,
            mean_q: None,
            stddev: self.schedule.value(self.counters.global_step),
            updates: self.counters.updates,
            wall_s: self.wall(),
            actor: "learner".into(),
        };
        self.eval_log.write(&row)?;
        self.eval_points.push((frame, result.mean));
        self.last_eval_frame = Some(frame);
        self.progress.eval(frame, result.mean, result.std);
        if result.physics_errors > 0 {
            self.progress.note(&format!(
                "warning: {} evaluation episode(s) ended early on a physics error",
                result.physics_errors
            ));
        }
        let title = format!(
            "{} — {:?} critic, {:?} obs, seed {}",
            self.config.task, self.config.critic, self.config.obs, self.config.seed
        );
        let curve = Curve {
            title: &title,
            eval: &self.eval_points,
            train: &self.train_points,
        };
        if let Err(e) = write_curve(&self.dir.join(CURVE_PNG), &curve) {
            self.progress.note(&format!("warning: {e}"));
        }
        Ok(())
    }

    /// Waits for the GIF being written, if any.
    pub fn join_gif_writer(&mut self) {
        if let Some(h) = self.gif_writer.take() {
            let _ = h.join();
        }
    }

    /// Seconds spent evaluating since the last call (excluded from training FPS).
    pub fn take_eval_seconds(&mut self) -> f64 {
        std::mem::take(&mut self.eval_seconds)
    }

    /// Evaluates at the end of training unless that frame was just evaluated.
    pub fn final_eval(
        &mut self,
        env: &mut dyn AgentEnv,
        first_seed: Option<u32>,
    ) -> Result<(), TrainError> {
        if self.last_eval_frame != Some(self.frame()) {
            self.evaluate(env, first_seed)?;
        }
        Ok(())
    }

    /// Writes a checkpoint if `checkpoint_every_frames` passed since the last one; returns
    /// whether it did.
    pub fn checkpoint_if_due(&mut self) -> Result<bool, TrainError> {
        if self.frame() >= self.last_ckpt_frame + self.config.checkpoint_every_frames {
            self.checkpoint()?;
            return Ok(true);
        }
        Ok(false)
    }

    /// Writes a checkpoint (and the replay with `save_replay`) now.
    pub fn checkpoint(&mut self) -> Result<(), TrainError> {
        self.counters.wall_seconds = self.wall();
        if self.config.save_replay {
            // The replay first: a checkpoint that says it has a replay always finds one.
            let replay = self
                .replay
                .read()
                .map_err(|_| crate::replay::PrefetchError::Poisoned)?;
            replay.save(&self.dir.join(REPLAY_FILE))?;
        }
        let state = TrainState {
            counters: self.counters.clone(),
            sampler_rng: self.sampler_rng.clone(),
            actor_rngs: self.actor_rngs.clone(),
            config_toml: self.config.to_toml(),
            last_eval_frame: self.last_eval_frame,
            has_replay: self.config.save_replay,
            broker: self.broker_cursor.clone(),
        };
        checkpoint::save(
            &self.dir.join(CHECKPOINT_FILE),
            &state,
            &self.agent.state_tensors(),
        )?;
        self.last_ckpt_frame = self.frame();
        Ok(())
    }
}

/// Env stream of the evaluation environment.
pub const EVAL_STREAM: u64 = u64::MAX;
