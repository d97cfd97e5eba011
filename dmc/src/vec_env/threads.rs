//! The thread backend: one worker thread per env (each thread owns its env and its GL
//! context). Buffers travel between the caller and the workers by move, so a step
//! allocates nothing.

use std::path::{Path, PathBuf};
use std::sync::mpsc::{channel, Receiver, Sender};
use std::thread::JoinHandle;

use super::StepResult;
use crate::error::{Error, Result};
use crate::pixel_env::{PixelEnv, PixelOptions};
use crate::task::TaskDef;

enum Command {
    Reset(Option<u32>),
    Step(Vec<f32>),
}

struct Reply {
    /// The action buffer, handed back for reuse.
    action: Vec<f32>,
    observation: Vec<u8>,
    reward: f64,
    discount: f64,
    last: bool,
    error: Option<Error>,
}

struct Worker {
    commands: Sender<(Command, Vec<u8>)>,
    replies: Receiver<Reply>,
    thread: Option<JoinHandle<()>>,
}

/// N envs on N threads.
pub(crate) struct Threads {
    workers: Vec<Worker>,
    spare_obs: Vec<Vec<u8>>,
    spare_actions: Vec<Vec<f32>>,
}

impl Threads {
    /// `n` (at least 1) envs, each built on its own thread; returns them with the
    /// observation and action lengths.
    pub fn new(
        def: &'static TaskDef,
        xml_dir: &Path,
        options: PixelOptions,
        n: usize,
    ) -> Result<(Threads, usize, usize)> {
        let mut workers = Vec::with_capacity(n);
        let mut sizes = (0, 0);
        for i in 0..n.max(1) {
            let (cmd_tx, cmd_rx) = channel::<(Command, Vec<u8>)>();
            let (rep_tx, rep_rx) = channel::<Reply>();
            let (ready_tx, ready_rx) = channel::<Result<(usize, usize)>>();
            let (dir, opts): (PathBuf, PixelOptions) = (xml_dir.to_path_buf(), options.clone());
            let thread = std::thread::Builder::new()
                .name(format!("dmc-env-{i}"))
                .spawn(move || worker_loop(def, &dir, opts, cmd_rx, rep_tx, ready_tx))
                .map_err(|e| Error::Worker {
                    worker: format!("{} worker thread {i}", def.name()),
                    reason: format!("cannot start worker thread: {e}"),
                })?;
            sizes = ready_rx.recv().map_err(|_| Error::Worker {
                worker: format!("{} worker thread {i}", def.name()),
                reason: "worker thread died while starting".into(),
            })??;
            workers.push(Worker {
                commands: cmd_tx,
                replies: rep_rx,
                thread: Some(thread),
            });
        }
        let (obs_len, action_len) = sizes;
        let n = workers.len();
        let threads = Threads {
            spare_obs: (0..n).map(|_| vec![0; obs_len]).collect(),
            spare_actions: (0..n).map(|_| vec![0.0; action_len]).collect(),
            workers,
        };
        Ok((threads, obs_len, action_len))
    }

    /// Resets env i with `seeds[i]` (or its own generator); see [`Threads::collect`].
    pub fn reset(
        &mut self,
        seeds: &[Option<u32>],
        observations: &mut [u8],
        results: &mut [StepResult],
    ) -> Result<()> {
        for (i, w) in self.workers.iter().enumerate() {
            let buf = std::mem::take(&mut self.spare_obs[i]);
            send(w, Command::Reset(seeds.get(i).copied().flatten()), buf)?;
        }
        self.collect(observations, results)
    }

    /// Steps env i with `actions[i·a..(i+1)·a]` (the caller checked the length).
    pub fn step(
        &mut self,
        actions: &[f32],
        observations: &mut [u8],
        results: &mut [StepResult],
    ) -> Result<()> {
        for (i, w) in self.workers.iter().enumerate() {
            let mut a = std::mem::take(&mut self.spare_actions[i]);
            let len = a.len();
            a.copy_from_slice(&actions[i * len..(i + 1) * len]);
            let buf = std::mem::take(&mut self.spare_obs[i]);
            send(w, Command::Step(a), buf)?;
        }
        self.collect(observations, results)
    }

    /// Gathers all replies (even after an error, so every buffer comes back).
    fn collect(&mut self, observations: &mut [u8], results: &mut [StepResult]) -> Result<()> {
        let mut first_error = None;
        let obs_len = observations.len() / self.workers.len();
        for (i, w) in self.workers.iter().enumerate() {
            let reply = w.replies.recv().map_err(|_| dead())?;
            observations[i * obs_len..(i + 1) * obs_len].copy_from_slice(&reply.observation);
            results[i] = StepResult {
                reward: reply.reward,
                discount: reply.discount,
                last: reply.last,
            };
            self.spare_obs[i] = reply.observation;
            if !reply.action.is_empty() {
                self.spare_actions[i] = reply.action;
            }
            if first_error.is_none() {
                first_error = reply.error;
            }
        }
        first_error.map_or(Ok(()), Err)
    }
}

fn dead() -> Error {
    Error::Worker {
        worker: "vectorised env".into(),
        reason: "a worker thread stopped".into(),
    }
}

fn send(w: &Worker, cmd: Command, buf: Vec<u8>) -> Result<()> {
    w.commands.send((cmd, buf)).map_err(|_| dead())
}

fn worker_loop(
    def: &'static TaskDef,
    xml_dir: &Path,
    options: PixelOptions,
    commands: Receiver<(Command, Vec<u8>)>,
    replies: Sender<Reply>,
    ready: Sender<Result<(usize, usize)>>,
) {
    let mut env = match PixelEnv::new(def, xml_dir, options) {
        Ok(env) => {
            let _ = ready.send(Ok((env.observation().len(), env.action_len())));
            env
        }
        Err(e) => {
            let _ = ready.send(Err(e));
            return;
        }
    };
    while let Ok((cmd, mut obs)) = commands.recv() {
        let (result, action) = match cmd {
            Command::Reset(seed) => (
                env.reset(seed).map(|s| (s.reward, s.discount, s.last)),
                Vec::new(),
            ),
            Command::Step(action) => (
                env.step(&action).map(|s| (s.reward, s.discount, s.last)),
                action,
            ),
        };
        obs.copy_from_slice(env.observation());
        let reply = match result {
            Ok((reward, discount, last)) => Reply {
                action,
                observation: obs,
                reward,
                discount,
                last,
                error: None,
            },
            Err(e) => Reply {
                action,
                observation: obs,
                reward: 0.0,
                discount: 1.0,
                last: false,
                error: Some(e),
            },
        };
        if replies.send(reply).is_err() {
            return;
        }
    }
}

impl Drop for Threads {
    fn drop(&mut self) {
        for w in &mut self.workers {
            // Closing the command channel ends the worker's loop.
            let (tx, _) = channel();
            drop(std::mem::replace(&mut w.commands, tx));
            if let Some(t) = w.thread.take() {
                let _ = t.join();
            }
        }
    }
}
