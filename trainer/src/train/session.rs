//! What a run holds whatever its actor layout: the run directory and its logs, the agent, the
//! replay, counters and RNG states, checkpointing, evaluation and the progress bar.

use crate::obs_shape::ObsShape;
use std::path::{Path, PathBuf};
use std::time::Instant;

use tch::Device;

use crate::agent::{Agent, AgentSpec, Batch};
use crate::broker::BrokerCursor;
use crate::checkpoint::{self, Counters, TrainState, CHECKPOINT_FILE};
use crate::config::{Config, ConfigError, ConvKernels, ObsMode};
use crate::csv_log::Row;
use crate::device;
use crate::env::AgentEnv;
use crate::replay::{Prefetcher, Replay, SharedReplay, REPLAY_FILE};
use crate::rng::Rng;
use crate::run_dir::{self, Versions};
use crate::run_lock::RunLock;
use crate::schedule::Schedule;
use crate::train::background_eval::BackgroundEval;
use crate::train::clock::RunClock;
use crate::train::error::TrainError;
use crate::train::eval::{evaluate, EvalPoint, EvalResult};
use crate::train::progress::Progress;
use crate::train::replay_budget::{mem_available, ReplayBudget};
use crate::train::run_logs::{MetricsAcc, RunLogs};

/// A training run in progress. The loops (`sync_loop`, `distributed`) drive it through its
/// methods; what it holds stays consistent (steps never pass the run's end, an episode is
/// counted when it is logged).
pub struct Session {
    config: Config,
    dir: PathBuf,
    agent: Agent,
    /// Shared with the sampler thread and the actors.
    replay: SharedReplay,
    schedule: Schedule,
    progress: Progress,
    logs: RunLogs,
    clock: RunClock,
    /// Update statistics since the last training row.
    metrics: MetricsAcc,
    position: Position,
    last_ckpt_frame: u64,
    /// Held while the run is written: a second trainer on this directory is refused.
    _lock: RunLock,
}

/// Where a run is: what a checkpoint stores besides the weights and the replay.
struct Position {
    counters: Counters,
    /// The sampler's RNG state after the last batch used.
    sampler_rng: Rng,
    actor_rngs: Vec<Rng>,
    /// With remote actors: the learner's place in the broker's episode stream.
    broker_cursor: Option<BrokerCursor>,
    last_eval_frame: Option<u64>,
}

impl Position {
    /// A new run's: counters at zero, RNG streams from the seed.
    fn fresh(config: &Config) -> Self {
        Position {
            counters: Counters::default(),
            sampler_rng: Rng::for_stream(config.seed, 1 << 20),
            actor_rngs: (0..config.actors as u64)
                .map(|i| Rng::for_stream(config.seed, i))
                .collect(),
            broker_cursor: None,
            last_eval_frame: None,
        }
    }

    /// A resumed run's: the checkpoint's, one more resume counted. Actors beyond those the
    /// checkpoint has (a resume with more of them) start from their seed streams.
    fn resumed(state: TrainState, config: &Config) -> Self {
        let mut position = Position::fresh(config);
        for (dst, src) in position.actor_rngs.iter_mut().zip(state.actor_rngs) {
            *dst = src;
        }
        position.counters = state.counters;
        position.counters.resumes += 1;
        position.sampler_rng = state.sampler_rng;
        position.broker_cursor = state.broker;
        position.last_eval_frame = state.last_eval_frame;
        position
    }
}

/// What a run directory's checkpoint restores.
struct Restored {
    position: Position,
    /// The checkpoint says the replay was saved with it.
    had_replay: bool,
    /// The saved replay, when it was saved and is still there.
    replay: Option<Replay>,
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
        // Checked here, resolved per machine (the run keeps the choice, not the answer).
        config
            .conv_kernels
            .resolve(config.precision)
            .map_err(|e| ConfigError::Value {
                key: "conv_kernels",
                reason: e.to_string(),
            })?;
        let schedule = config.schedule()?;
        let spec = AgentSpec::from_config(&config, probe.obs_shape(), probe.action_dim());
        tch::manual_seed(config.seed as i64);
        let mut agent = Agent::new(spec, device);
        let layout = probe.obs_shape();
        let budget = ReplayBudget::new(&config, layout, probe.action_dim());

        let (dir, lock, restored) = match resume {
            None => {
                let dir = run_dir::create(&config)?;
                let lock = RunLock::acquire(&dir)?;
                (dir, lock, None)
            }
            Some(dir) => {
                // Before anything in it is read or rewritten (its config, its logs).
                let lock = RunLock::acquire(dir)?;
                let restored = restore(dir, &config, &mut agent, layout, probe.action_dim())?;
                (dir.to_path_buf(), lock, Some(restored))
            }
        };
        let resumed = restored.is_some();
        let (position, had_replay, replay) = match restored {
            Some(r) => (r.position, r.had_replay, r.replay),
            None => (Position::fresh(&config), false, None),
        };
        let replay_restored = replay.is_some();
        let replay = match replay {
            Some(r) => r,
            None => {
                budget.check_fits(mem_available())?;
                Replay::new(
                    layout,
                    probe.action_dim(),
                    config.replay_capacity,
                    config.nstep,
                    config.discount as f32,
                )
            }
        };

        let counters = &position.counters;
        let frame = counters.global_step * config.action_repeat as u64;
        let progress = Progress::new(config.train_frames, frame, show_progress);
        progress.note(&format!(
            "run {}\n  {}; {}",
            dir.display(),
            describe(&config, device),
            budget.describe(replay_restored)
        ));
        if resumed {
            let replay_note = match (had_replay, replay_restored) {
                (_, true) => "",
                (true, false) => "; replay.d3rq missing, the replay is rebuilt",
                (false, false) => {
                    "; the replay is rebuilt from new experience before updates continue"
                }
            };
            progress.note(&format!(
                "resumed at frame {frame} (step {}, {} updates){replay_note}",
                counters.global_step, counters.updates,
            ));
        }
        run_dir::write_run_info(
            &dir,
            &device::describe(device),
            counters.resumes,
            &Versions::current(),
        )?;
        Ok(Session {
            _lock: lock,
            logs: RunLogs::open(&dir)?,
            clock: RunClock::start(counters.wall_seconds, frame),
            last_ckpt_frame: frame,
            config,
            dir,
            agent,
            replay: SharedReplay::new(replay),
            schedule,
            progress,
            metrics: MetricsAcc::default(),
            position,
        })
    }

    /// The resolved configuration.
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// The run directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The learner's agent.
    pub fn agent(&self) -> &Agent {
        &self.agent
    }

    /// The replay, shared with the sampler thread and actors.
    pub fn replay(&self) -> &SharedReplay {
        &self.replay
    }

    /// The σ schedule.
    pub fn schedule(&self) -> Schedule {
        self.schedule
    }

    /// The progress bar (and the run's notes on stderr).
    pub fn progress(&self) -> &Progress {
        &self.progress
    }

    /// Steps, episodes, updates and resumes so far.
    pub fn counters(&self) -> &Counters {
        &self.position.counters
    }

    /// Sets the agent steps taken over all actors, capped at the run's end.
    pub fn set_steps(&mut self, steps: u64) {
        self.position.counters.global_step = steps.min(self.config.train_steps());
    }

    /// The RNG state of actor `index`.
    pub fn actor_rng(&self, index: usize) -> &Rng {
        &self.position.actor_rngs[index]
    }

    /// Records actor `index`'s RNG state after its last finished episode (checkpointed).
    pub fn set_actor_rng(&mut self, index: usize, rng: Rng) {
        self.position.actor_rngs[index] = rng;
    }

    /// With remote actors: the learner's place in the broker's episode stream.
    pub fn broker_cursor(&self) -> Option<&BrokerCursor> {
        self.position.broker_cursor.as_ref()
    }

    /// Records the broker cursor that matches the replay and counters (checkpointed with them).
    pub fn set_broker_cursor(&mut self, cursor: BrokerCursor) {
        self.position.broker_cursor = Some(cursor);
    }

    /// Frames so far.
    pub fn frame(&self) -> u64 {
        self.position.counters.global_step * self.config.action_repeat as u64
    }

    /// Training wall time so far (over resumes).
    pub fn wall(&self) -> f64 {
        self.clock.wall()
    }

    /// The replay's layout.
    pub fn layout(&self) -> ObsShape {
        self.agent.spec().obs
    }

    /// The seed of the reset that starts episode `episode` (0, 1, …) of env stream `stream`
    /// (0.. actors; `EVAL_STREAM`, the evaluation env, where `episode` is the frame an
    /// evaluation starts at): DrQ-v2's seed for episode 0, and for each later one a seed drawn
    /// from (seed, stream, episode). Every reset of the one-actor loop and every evaluation
    /// is thus a function of the run's position, so a run resumed from a checkpoint resets
    /// its environments exactly as the run that never stopped.
    pub fn episode_seed(&self, stream: u64, episode: u64) -> u32 {
        if episode == 0 {
            let base = if stream == EVAL_STREAM { 0 } else { stream };
            return (self.config.seed + base) as u32;
        }
        let of_stream = Rng::for_stream(self.config.seed, stream).next_u64();
        Rng::for_stream(of_stream, episode).next_u64() as u32
    }

    /// The seed of the evaluation starting now ([`Session::episode_seed`]); its later episodes
    /// continue the env's generator.
    fn eval_seed(&self) -> u32 {
        self.episode_seed(EVAL_STREAM, self.frame())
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
        let device = self.agent.device();
        let channels_last = self.config.channels_last;
        Prefetcher::spawn(
            self.replay.clone(),
            self.config.batch_size,
            self.config.obs == ObsMode::Pixels,
            self.position.sampler_rng.clone(),
            self.config.prefetch_batches,
            move |host| Batch::from_host(&host, device, channels_last),
        )
    }

    /// One learner update with a prepared batch.
    pub fn update(&mut self, prefetcher: &Prefetcher<Batch>) -> Result<(), TrainError> {
        let prepared = prefetcher.next()?;
        let std = self.schedule.value(self.position.counters.global_step);
        let started = Instant::now();
        let stats = self.agent.update(&prepared.item, std)?;
        // Reading the statistics waits for a CUDA update to finish, so the time is its own.
        let values = stats.values()?;
        let seconds = started.elapsed().as_secs_f64();
        self.position.sampler_rng = prepared.rng_after;
        self.position.counters.updates += 1;
        self.metrics.add(values, seconds);
        Ok(())
    }

    /// Counts and logs a finished training episode collected by `actor` (`local-K`,
    /// `remote-K`).
    pub fn log_episode(
        &mut self,
        ret: f64,
        length: u64,
        fps: f64,
        actor: &str,
    ) -> Result<(), TrainError> {
        self.position.counters.global_episode += 1;
        let means = self.metrics.take();
        let frame = self.frame();
        let row = Row {
            frame,
            step: self.position.counters.global_step,
            episode: self.position.counters.global_episode,
            episode_return: ret,
            episode_length: length as f64,
            return_std: None,
            fps,
            critic_loss: means.critic_loss,
            actor_loss: means.actor_loss,
            mean_q: means.mean_q,
            stddev: self.schedule.value(self.position.counters.global_step),
            updates: self.position.counters.updates,
            wall_s: self.wall(),
            actor: actor.to_string(),
            update_ms: means.update_ms,
        };
        self.logs.train_row(&row)?;
        self.progress.episode(frame, ret, fps, means.update_ms);
        Ok(())
    }

    /// Whether an evaluation is due at the current step (DrQ-v2: every `eval_every_frames`,
    /// from frame 0; never twice at one frame).
    pub fn eval_due(&self) -> bool {
        let every = (self.config.eval_every_frames / self.config.action_repeat as u64).max(1);
        self.position.counters.global_step.is_multiple_of(every)
            && self.position.last_eval_frame != Some(self.frame())
    }

    /// Whether an evaluation is due when steps advance in jumps (distributed actors): the
    /// frame count crossed a multiple of `eval_every_frames` since the last evaluation.
    pub fn eval_due_crossing(&self) -> bool {
        let every = self.config.eval_every_frames.max(1);
        match self.position.last_eval_frame {
            None => true,
            Some(last) => self.frame() / every > last / every,
        }
    }

    /// Evaluates the current policy on `env` (on this thread), logs it, redraws the curve and
    /// the GIF.
    pub fn evaluate(&mut self, env: &mut dyn AgentEnv) -> Result<(), TrainError> {
        let eval_start = Instant::now();
        let result = evaluate(
            &self.agent.policy,
            env,
            self.config.eval_episodes,
            Some(self.eval_seed()),
            self.config.save_gif,
        )?;
        let point = self.eval_point(eval_start.elapsed().as_secs_f64());
        self.log_evaluation(point, result)
    }

    /// Hands the current weights to the evaluation beside training.
    pub fn start_background_eval(
        &mut self,
        background: &mut BackgroundEval,
    ) -> Result<(), TrainError> {
        let weights = self.agent.policy.host_weights()?;
        let seed = self.eval_seed();
        // It overlaps training: no seconds to leave out of training frames/s.
        let point = self.eval_point(0.0);
        background.submit(point, weights, Some(seed))
    }

    /// The run's position for an evaluation taken now that took `seconds` of training time.
    fn eval_point(&mut self, seconds: f64) -> EvalPoint {
        let frame = self.frame();
        EvalPoint {
            frame,
            step: self.position.counters.global_step,
            episode: self.position.counters.global_episode,
            updates: self.position.counters.updates,
            stddev: self.schedule.value(self.position.counters.global_step),
            fps: self.clock.eval_done(frame, seconds),
        }
    }

    /// Logs an evaluation of the weights at `point`: its row, the GIF, the curve.
    pub fn log_evaluation(
        &mut self,
        point: EvalPoint,
        mut result: EvalResult,
    ) -> Result<(), TrainError> {
        if let Some(recording) = result.recording.take() {
            self.logs.write_gif(recording);
        }
        let row = Row {
            frame: point.frame,
            step: point.step,
            episode: point.episode,
            episode_return: result.mean,
            episode_length: result.mean_length,
            return_std: Some(result.std),
            fps: point.fps,
            critic_loss: None,
            actor_loss: None,
            mean_q: None,
            stddev: point.stddev,
            updates: point.updates,
            wall_s: self.wall(),
            actor: "learner".into(),
            update_ms: None,
        };
        self.logs.eval_row(&row)?;
        self.position.last_eval_frame = Some(point.frame);
        self.progress.eval(point.frame, result.mean, result.std);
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
        if let Err(e) = self.logs.redraw_curve(&title) {
            self.progress.note(&format!("warning: {e}"));
        }
        Ok(())
    }

    /// Waits for the GIF being written, if any.
    pub fn join_gif_writer(&mut self) {
        self.logs.join_gif_writer();
    }

    /// Seconds spent evaluating since the last call (excluded from training FPS).
    pub fn take_eval_seconds(&mut self) -> f64 {
        self.clock.take_eval_seconds()
    }

    /// With the evaluation beside training: waits for the one in flight, then evaluates the
    /// final weights unless that frame was just evaluated.
    pub fn final_background_eval(
        &mut self,
        background: &mut BackgroundEval,
    ) -> Result<(), TrainError> {
        if let Some(done) = background.wait()? {
            self.log_evaluation(done.point, done.result)?;
        }
        if self.position.last_eval_frame != Some(self.frame()) {
            self.start_background_eval(background)?;
            if let Some(done) = background.wait()? {
                self.log_evaluation(done.point, done.result)?;
            }
        }
        Ok(())
    }

    /// Evaluates at the end of training unless that frame was just evaluated.
    pub fn final_eval(&mut self, env: &mut dyn AgentEnv) -> Result<(), TrainError> {
        if self.position.last_eval_frame != Some(self.frame()) {
            self.evaluate(env)?;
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
        self.position.counters.wall_seconds = self.wall();
        if self.config.save_replay {
            // The replay first: a checkpoint that says it has a replay always finds one.
            let replay = self.replay.read()?;
            replay.save(&self.dir.join(REPLAY_FILE))?;
        }
        let state = TrainState {
            counters: self.position.counters.clone(),
            sampler_rng: self.position.sampler_rng.clone(),
            actor_rngs: self.position.actor_rngs.clone(),
            config_toml: self.config.to_toml(),
            last_eval_frame: self.position.last_eval_frame,
            has_replay: self.config.save_replay,
            broker: self.position.broker_cursor.clone(),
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

/// Reads the checkpoint of the run in `dir` into `agent`, cuts its logs back to it, and loads
/// its saved replay if it has one; writes the configuration the resumed run uses.
fn restore(
    dir: &Path,
    config: &Config,
    agent: &mut Agent,
    layout: ObsShape,
    action_dim: usize,
) -> Result<Restored, TrainError> {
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
    run_dir::write_config(dir, config)?;
    let state = ckpt.state;
    let frame = state.counters.global_step * config.action_repeat as u64;
    RunLogs::truncate_for_resume(dir, frame, state.last_eval_frame)?;
    let saved = dir.join(REPLAY_FILE);
    let had_replay = state.has_replay;
    let replay = if had_replay && saved.exists() {
        Some(Replay::load(
            &saved,
            layout,
            action_dim,
            config.replay_capacity,
        )?)
    } else {
        None
    };
    Ok(Restored {
        position: Position::resumed(state, config),
        had_replay,
        replay,
    })
}

/// `TASK Pixels obs, Distributional critic, encoder Bf16 channels-last, MLPs F32; 1 actor
/// (synchronous) on cpu (2 threads)`, for the run's first lines.
fn describe(config: &Config, device: Device) -> String {
    let actors = match config.actors {
        0 => "no local actors (remote ones through the broker)".to_string(),
        1 => "1 actor (synchronous)".to_string(),
        n => format!("{n} actors"),
    };
    format!(
        "{} {:?} obs, {:?} critic, encoder {:?}{}{}, MLPs {:?}; {actors} on {}",
        config.task,
        config.obs,
        config.critic,
        config.precision,
        if config.channels_last {
            " channels-last"
        } else {
            ""
        },
        if config.obs == ObsMode::Pixels
            && device == Device::Cpu
            && config.conv_kernels.resolve(config.precision) == Ok(ConvKernels::Native)
        {
            " (native conv kernels)"
        } else {
            ""
        },
        config.mlp_precision,
        device::describe(device),
    )
}
