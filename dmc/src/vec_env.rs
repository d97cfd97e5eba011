//! [`VecPixelEnv`]: N pixel environments stepped in parallel, one worker thread each
//! (each thread owns its env and its GL context). Buffers travel between the caller and
//! the workers by move, so a step allocates nothing.

use std::path::{Path, PathBuf};
use std::sync::mpsc::{channel, Receiver, Sender};
use std::thread::JoinHandle;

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

/// N pixel environments of one task on N threads.
pub struct VecPixelEnv {
    workers: Vec<Worker>,
    /// Observations of all envs, `[n, 3·stack, size, size]`.
    observations: Vec<u8>,
    obs_len: usize,
    action_len: usize,
    spare_obs: Vec<Vec<u8>>,
    spare_actions: Vec<Vec<f32>>,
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
        let mut workers = Vec::with_capacity(n);
        let mut sizes = None;
        for i in 0..n.max(1) {
            let (cmd_tx, cmd_rx) = channel::<(Command, Vec<u8>)>();
            let (rep_tx, rep_rx) = channel::<Reply>();
            let (ready_tx, ready_rx) = channel::<Result<(usize, usize)>>();
            let (dir, opts): (PathBuf, PixelOptions) = (xml_dir.to_path_buf(), options.clone());
            let thread = std::thread::Builder::new()
                .name(format!("dmc-env-{i}"))
                .spawn(move || worker_loop(def, &dir, opts, cmd_rx, rep_tx, ready_tx))
                .map_err(|e| Error::Reset {
                    task: def.name(),
                    reason: format!("cannot start worker thread: {e}"),
                })?;
            let shape = ready_rx.recv().map_err(|_| Error::Reset {
                task: def.name(),
                reason: "worker thread died while starting".into(),
            })??;
            sizes = Some(shape);
            workers.push(Worker {
                commands: cmd_tx,
                replies: rep_rx,
                thread: Some(thread),
            });
        }
        let (obs_len, action_len) = sizes.expect("at least one worker");
        let n = workers.len();
        Ok(VecPixelEnv {
            observations: vec![0; n * obs_len],
            spare_obs: (0..n).map(|_| vec![0; obs_len]).collect(),
            spare_actions: (0..n).map(|_| vec![0.0; action_len]).collect(),
            results: vec![
                StepResult {
                    reward: 0.0,
                    discount: 1.0,
                    last: false
                };
                n
            ],
            workers,
            obs_len,
            action_len,
        })
    }

    /// Number of environments.
    pub fn len(&self) -> usize {
        self.workers.len()
    }

    /// Whether there are none (never: at least one is made).
    pub fn is_empty(&self) -> bool {
        self.workers.is_empty()
    }

    /// Values per observation.
    pub fn observation_len(&self) -> usize {
        self.obs_len
    }

    /// Action dimensions per env.
    pub fn action_len(&self) -> usize {
        self.action_len
    }

    /// Resets every env; env i gets `seeds[i]` (or continues its generator).
    pub fn reset(&mut self, seeds: &[Option<u32>]) -> Result<&[u8]> {
        for (i, w) in self.workers.iter().enumerate() {
            let buf = std::mem::take(&mut self.spare_obs[i]);
            send(w, Command::Reset(seeds.get(i).copied().flatten()), buf)?;
        }
        self.collect()?;
        Ok(&self.observations)
    }

    /// Steps every env with its slice of `actions` (`n × action_len`, in [-1, 1]).
    pub fn step(&mut self, actions: &[f32]) -> Result<(&[u8], &[StepResult])> {
        if actions.len() != self.len() * self.action_len {
            return Err(Error::BadAction {
                task: "vectorised env".into(),
                reason: format!(
                    "{} values given, expected {} envs × {}",
                    actions.len(),
                    self.len(),
                    self.action_len
                ),
            });
        }
        for (i, w) in self.workers.iter().enumerate() {
            let mut a = std::mem::take(&mut self.spare_actions[i]);
            a.copy_from_slice(&actions[i * self.action_len..(i + 1) * self.action_len]);
            let buf = std::mem::take(&mut self.spare_obs[i]);
            send(w, Command::Step(a), buf)?;
        }
        self.collect()?;
        Ok((&self.observations, &self.results))
    }

    /// Gathers all replies (even after an error, so every buffer comes back).
    fn collect(&mut self) -> Result<()> {
        let mut first_error = None;
        for (i, w) in self.workers.iter().enumerate() {
            let reply = w.replies.recv().map_err(|_| dead())?;
            self.observations[i * self.obs_len..(i + 1) * self.obs_len]
                .copy_from_slice(&reply.observation);
            self.results[i] = StepResult {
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
    Error::Reset {
        task: "vectorised env".into(),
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

impl Drop for VecPixelEnv {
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
