//! [`VecPixelEnv`]: N pixel environments of one task stepped in parallel, on N threads
//! ([`VecPixelEnv::new`]) or in N worker processes ([`VecPixelEnv::spawn_processes`]).
//!
//! Threads are the simple choice, but they do not scale rendering: Mesa's llvmpipe has one
//! rasterizer per screen and OSMesa one screen per process, so the threads' frames are
//! rasterized one at a time. Worker processes each have their own, and their frames/s grow
//! with the workers up to the cores. Both give the same observations, rewards and errors.

mod deadline;
mod processes;
mod threads;
pub(crate) mod wire;

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use crate::error::{Error, Result};
use crate::pixel_env::PixelOptions;
use crate::task::TaskDef;

/// The per-env results of a vectorised step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepResult {
    /// Summed reward over the action repeats.
    pub reward: f64,
    /// Product of discounts.
    pub discount: f64,
    /// Episode ended.
    pub last: bool,
}

/// How long the process backend waits for its workers before calling one hung: it is then
/// killed and the call fails with an [`Error::Worker`] naming it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProcessOptions {
    /// For building its env (loading the model, creating the GL context), from the hello to
    /// the ready reply; [`ProcessOptions::DEFAULT_START_TIMEOUT`] by default, as that takes
    /// seconds on a loaded machine.
    pub start_timeout: Duration,
    /// For answering one command (a reset or a step, which take milliseconds);
    /// [`ProcessOptions::DEFAULT_REPLY_TIMEOUT`] by default, room for a machine loaded many
    /// times over.
    pub reply_timeout: Duration,
}

impl ProcessOptions {
    /// 120 s.
    pub const DEFAULT_START_TIMEOUT: Duration = Duration::from_secs(120);
    /// 60 s.
    pub const DEFAULT_REPLY_TIMEOUT: Duration = Duration::from_secs(60);
}

impl Default for ProcessOptions {
    fn default() -> Self {
        ProcessOptions {
            start_timeout: Self::DEFAULT_START_TIMEOUT,
            reply_timeout: Self::DEFAULT_REPLY_TIMEOUT,
        }
    }
}

enum Backend {
    Threads(threads::Threads),
    Processes(processes::Processes),
}

/// N pixel environments of one task, each on its own thread or in its own process.
pub struct VecPixelEnv {
    backend: Backend,
    n: usize,
    /// Observations of all envs, `[n, 3·stack, size, size]`.
    observations: Vec<u8>,
    obs_len: usize,
    action_len: usize,
    results: Vec<StepResult>,
}

impl VecPixelEnv {
    /// `n` copies of task `def`, each built on its own worker thread.
    pub fn new(
        def: &'static TaskDef,
        xml_dir: &Path,
        options: PixelOptions,
        n: usize,
    ) -> Result<VecPixelEnv> {
        let (threads, obs_len, action_len) = threads::Threads::new(def, xml_dir, options, n)?;
        Ok(VecPixelEnv::with(
            Backend::Threads(threads),
            n,
            obs_len,
            action_len,
        ))
    }

    /// `n` copies of task `def`, each in its own worker process started with `command`: a
    /// program that calls [`crate::worker::serve`] with its stdin and stdout, such as
    /// `dmc worker` (`Command::new("dmc").arg("worker")`). Its stdin, stdout and stderr
    /// are replaced by pipes; its environment gets `LP_NUM_THREADS=1` when `n` reaches
    /// the number of cores, unless that variable is set here or on `command` already, and
    /// `D3RQ_GL` naming this process's GL backend if one is loaded (unless set on `command`).
    /// All workers start at once; this returns when every one has built its env.
    ///
    /// A worker that cannot start, exits, crashes, writes anything but the protocol or
    /// hangs (see [`ProcessOptions`] for how long it may take) gives an
    /// [`Error::Worker`] naming the worker (index and pid), how its process ended and the
    /// end of its stderr — for that call and every later one. Dropping the env stops the
    /// workers (killing any that do not exit within a second) and reaps them.
    pub fn spawn_processes(
        def: &'static TaskDef,
        xml_dir: &Path,
        options: PixelOptions,
        n: usize,
        command: Command,
    ) -> Result<VecPixelEnv> {
        Self::spawn_processes_with(def, xml_dir, options, n, command, ProcessOptions::default())
    }

    /// [`VecPixelEnv::spawn_processes`] with the workers' timeouts chosen.
    pub fn spawn_processes_with(
        def: &'static TaskDef,
        xml_dir: &Path,
        options: PixelOptions,
        n: usize,
        command: Command,
        process_options: ProcessOptions,
    ) -> Result<VecPixelEnv> {
        let (procs, obs_len, action_len) =
            processes::Processes::spawn(def, xml_dir, options, n, command, process_options)?;
        Ok(VecPixelEnv::with(
            Backend::Processes(procs),
            n,
            obs_len,
            action_len,
        ))
    }

    fn with(backend: Backend, n: usize, obs_len: usize, action_len: usize) -> VecPixelEnv {
        let n = n.max(1);
        VecPixelEnv {
            backend,
            n,
            observations: vec![0; n * obs_len],
            obs_len,
            action_len,
            results: vec![
                StepResult {
                    reward: 0.0,
                    discount: 1.0,
                    last: false
                };
                n
            ],
        }
    }

    /// Number of environments.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Whether there are none (never: at least one is made).
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Values per observation.
    pub fn observation_len(&self) -> usize {
        self.obs_len
    }

    /// Action dimensions per env.
    pub fn action_len(&self) -> usize {
        self.action_len
    }

    /// The worker processes' ids in env order (`None` for the thread backend), e.g. to
    /// pin them to cores or watch them.
    pub fn worker_pids(&self) -> Option<Vec<u32>> {
        match &self.backend {
            Backend::Threads(_) => None,
            Backend::Processes(p) => Some(p.pids()),
        }
    }

    /// Resets every env; env i gets `seeds[i]` (or continues its generator).
    pub fn reset(&mut self, seeds: &[Option<u32>]) -> Result<&[u8]> {
        let (obs, results) = (&mut self.observations, &mut self.results);
        match &mut self.backend {
            Backend::Threads(t) => t.reset(seeds, obs, results)?,
            Backend::Processes(p) => p.reset(seeds, obs, results)?,
        }
        Ok(&self.observations)
    }

    /// Steps every env with its slice of `actions` (`n × action_len`, in [-1, 1]).
    /// An action of the wrong length is refused before any env moves; a non-finite one
    /// is refused by its env (which stays as it was) after the others have stepped.
    pub fn step(&mut self, actions: &[f32]) -> Result<(&[u8], &[StepResult])> {
        if actions.len() != self.n * self.action_len {
            return Err(Error::BadAction {
                task: "vectorised env".into(),
                reason: format!(
                    "{} values given, expected {} envs × {}",
                    actions.len(),
                    self.n,
                    self.action_len
                ),
            });
        }
        let (obs, results) = (&mut self.observations, &mut self.results);
        match &mut self.backend {
            Backend::Threads(t) => t.step(actions, obs, results)?,
            Backend::Processes(p) => p.step(actions, obs, results)?,
        }
        Ok((&self.observations, &self.results))
    }
}
