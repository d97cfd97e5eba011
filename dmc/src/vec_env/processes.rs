//! The process backend: one worker process per env, each serving a [`PixelEnv`] with
//! [`crate::worker::serve`] over its stdin and stdout (protocol in [`crate::worker`]).
//! Each process has its own OSMesa screen and so its own llvmpipe rasterizer, which
//! threads of one process share (and wait on).
//!
//! A step writes every worker's command before reading any reply, so the workers run at
//! the same time; replies are read straight into the caller's observation buffer, and
//! the command bytes go through one reused buffer, so a step allocates nothing.
//!
//! [`PixelEnv`]: crate::PixelEnv

use std::io::{self, BufReader, Read, Write};
use std::path::Path;
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use super::deadline::DeadlineReader;
use super::wire::PROTOCOL_VERSION;
use super::wire::{self, Hello};
use super::{ProcessOptions, StepResult};
use crate::error::{Error, Result};
use crate::pixel_env::PixelOptions;
use crate::task::TaskDef;

/// How much of a worker's stderr is kept for error messages.
const STDERR_TAIL: usize = 4096;
/// How long a worker that closed its pipe gets to exit on its own before it is killed
/// (so its own exit status, not our kill, is reported).
const EXIT_GRACE: Duration = Duration::from_millis(500);
/// How long dropped workers get to exit after a shutdown before they are killed.
const SHUTDOWN_GRACE: Duration = Duration::from_secs(1);

struct Worker {
    /// "cartpole_swingup worker 1 (pid 1234)", for errors.
    who: String,
    child: Child,
    stdin: Option<ChildStdin>,
    stdout: BufReader<DeadlineReader<ChildStdout>>,
    /// The last [`STDERR_TAIL`] bytes the worker wrote to stderr, filled by `stderr_thread`.
    stderr: Arc<Mutex<Vec<u8>>>,
    stderr_thread: Option<JoinHandle<()>>,
    /// Set once the worker has failed (exited, broke the protocol): the error, rebuilt
    /// for every later call, so a broken env keeps saying why instead of hanging.
    failed: Option<(String, String)>,
}

/// N envs in N child processes.
pub(crate) struct Processes {
    workers: Vec<Worker>,
    /// Command bytes of one worker, reused.
    buf: Vec<u8>,
    obs_len: usize,
    /// How long a worker may take to build its env, and then to answer a command, before it
    /// is called hung and killed.
    start_timeout: Duration,
    reply_timeout: Duration,
}

impl Processes {
    /// Starts `n` (at least 1) workers with `command`, all at once, then waits until each
    /// has built its env. Returns them with the observation and action lengths.
    pub fn spawn(
        def: &'static TaskDef,
        xml_dir: &Path,
        options: PixelOptions,
        n: usize,
        mut command: Command,
        process_options: ProcessOptions,
    ) -> Result<(Processes, usize, usize)> {
        let n = n.max(1);
        let task = def.name();
        // The workers may run in another directory: give them an absolute path.
        let xml_dir = std::path::absolute(xml_dir).map_err(|e| Error::ModelNotFound {
            what: "folder".into(),
            path: format!("{} ({e})", xml_dir.display()),
        })?;
        let hello = Hello {
            version: PROTOCOL_VERSION,
            task: task.clone(),
            xml_dir,
            options,
        };
        let mut hello_bytes = Vec::new();
        hello.encode(&mut hello_bytes).map_err(|e| Error::Worker {
            worker: task.clone(),
            reason: format!("cannot describe the env to its workers: {e}"),
        })?;
        set_rasterizer_threads(&mut command, n);
        pass_gl_backend(&mut command);
        command
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped());

        let mut this = Processes {
            workers: Vec::with_capacity(n),
            buf: Vec::new(),
            obs_len: 0,
            start_timeout: process_options.start_timeout,
            reply_timeout: process_options.reply_timeout,
        };
        for index in 0..n {
            let worker = start(&task, index, &mut command).map_err(|e| Error::Worker {
                worker: format!("{task} worker {index}"),
                reason: format!(
                    "cannot start the worker process {command:?}: {e}; pass a command that runs \
                     a program calling dmc::worker::serve, such as `dmc worker`"
                ),
            })?;
            this.workers.push(worker); // from here on, Drop reaps it
        }
        for i in 0..n {
            this.send(i, &hello_bytes);
        }
        let mut sizes: Option<(usize, usize)> = None;
        for i in 0..n {
            if this.workers[i].failed.is_some() {
                return Err(this.error(i));
            }
            let got = match this.read_ready(i) {
                Ok(Ok(got)) => got,
                // The worker could not build the env (the same error as in-process).
                Ok(Err(env_error)) => return Err(env_error),
                Err(e) => return Err(this.fail(i, "starting its env", e)),
            };
            match sizes {
                None => sizes = Some(got),
                Some(first) if first != got => {
                    return Err(Error::Worker {
                        worker: this.workers[i].who.clone(),
                        reason: format!(
                            "its env has (observation, action) lengths {got:?}, worker 0's \
                             {first:?}: all workers must run the same build"
                        ),
                    })
                }
                Some(_) => {}
            }
        }
        let (obs_len, action_len) = sizes.unwrap_or((0, 0));
        this.obs_len = obs_len;
        Ok((this, obs_len, action_len))
    }

    /// The workers' process ids, in env order.
    pub fn pids(&self) -> Vec<u32> {
        self.workers.iter().map(|w| w.child.id()).collect()
    }

    pub fn reset(
        &mut self,
        seeds: &[Option<u32>],
        observations: &mut [u8],
        results: &mut [StepResult],
    ) -> Result<()> {
        self.check_alive()?;
        for i in 0..self.workers.len() {
            let seed = seeds.get(i).copied().flatten();
            self.buf.clear();
            self.buf.push(wire::CMD_RESET);
            self.buf.push(seed.is_some() as u8);
            wire::put_u32(&mut self.buf, seed.unwrap_or(0));
            let buf = std::mem::take(&mut self.buf);
            self.send(i, &buf);
            self.buf = buf;
        }
        self.collect("reset", observations, results)
    }

    pub fn step(
        &mut self,
        actions: &[f32],
        observations: &mut [u8],
        results: &mut [StepResult],
    ) -> Result<()> {
        self.check_alive()?;
        let per_env = actions.len() / self.workers.len();
        for i in 0..self.workers.len() {
            self.buf.clear();
            self.buf.push(wire::CMD_STEP);
            wire::put_u32(&mut self.buf, per_env as u32);
            for a in &actions[i * per_env..(i + 1) * per_env] {
                self.buf.extend_from_slice(&a.to_le_bytes());
            }
            let buf = std::mem::take(&mut self.buf);
            self.send(i, &buf);
            self.buf = buf;
        }
        self.collect("step", observations, results)
    }

    /// A worker that failed earlier fails every later call, before any is stepped (so
    /// the others stay in step with each other).
    fn check_alive(&self) -> Result<()> {
        match self.workers.iter().position(|w| w.failed.is_some()) {
            Some(i) => Err(self.error(i)),
            None => Ok(()),
        }
    }

    /// Writes `bytes` to worker `i`; a failure marks it failed (reported by `collect`).
    fn send(&mut self, i: usize, bytes: &[u8]) {
        let w = &mut self.workers[i];
        let result = match w.stdin.as_mut() {
            Some(stdin) => stdin.write_all(bytes).and_then(|()| stdin.flush()),
            None => Err(io::Error::new(io::ErrorKind::BrokenPipe, "input closed")),
        };
        if let Err(e) = result {
            self.fail(i, "sending a command", e);
        }
    }

    /// Reads every worker's reply (even after an error, so the pipes stay in step) and
    /// returns the first error.
    fn collect(
        &mut self,
        what: &str,
        observations: &mut [u8],
        results: &mut [StepResult],
    ) -> Result<()> {
        let mut first_error = None;
        let obs_len = self.obs_len;
        for i in 0..self.workers.len() {
            if self.workers[i].failed.is_some() {
                first_error.get_or_insert_with(|| self.error(i));
                continue;
            }
            let obs = &mut observations[i * obs_len..(i + 1) * obs_len];
            let w = &mut self.workers[i];
            w.stdout.get_mut().wait_at_most(self.reply_timeout);
            match read_reply(&mut w.stdout, obs, &w.who) {
                Ok(Ok(result)) => results[i] = result,
                Ok(Err(env_error)) => {
                    results[i] = StepResult {
                        reward: 0.0,
                        discount: 1.0,
                        last: false,
                    };
                    first_error.get_or_insert(env_error);
                }
                Err(e) => {
                    let e = self.fail(i, &format!("reading the reply to {what}"), e);
                    first_error.get_or_insert(e);
                }
            }
        }
        first_error.map_or(Ok(()), Err)
    }

    /// Reads the ready reply: the observation and action lengths.
    fn read_ready(&mut self, i: usize) -> io::Result<Result<(usize, usize)>> {
        let w = &mut self.workers[i];
        w.stdout.get_mut().wait_at_most(self.start_timeout);
        let (r, who) = (&mut w.stdout, &w.who);
        wire::read_magic(r, wire::REPLY_MAGIC)?;
        match wire::read_u8(r)? {
            wire::STATUS_OK => {
                let version = wire::read_u32(r)?;
                if version != PROTOCOL_VERSION {
                    return Err(wire::invalid(format!(
                        "the worker speaks protocol version {version}, this env \
                         {PROTOCOL_VERSION}: run the worker from the same build"
                    )));
                }
                let obs_len = wire::read_u32(r)? as usize;
                let action_len = wire::read_u32(r)? as usize;
                Ok(Ok((obs_len, action_len)))
            }
            wire::STATUS_ERROR => Ok(Err(wire::read_error(r, who)?)),
            s => Err(wire::invalid(format!("unknown reply status {s}"))),
        }
    }

    /// Marks worker `i` failed while `doing` something, reaps it, and returns the error:
    /// what failed, how the process ended and the end of its stderr.
    fn fail(&mut self, i: usize, doing: &str, e: io::Error) -> Error {
        let w = &mut self.workers[i];
        let who = w.who.clone();
        if w.failed.is_none() {
            w.stdin = None;
            let how = if e.kind() == io::ErrorKind::UnexpectedEof {
                "its output ended".to_string()
            } else {
                e.to_string()
            };
            let status = reap(&mut w.child, EXIT_GRACE);
            let stderr = stderr_tail(w);
            let reason = format!("{doing} failed ({how}); the process {status}; {stderr}");
            w.failed = Some((who, reason));
        }
        self.error(i)
    }

    fn error(&self, i: usize) -> Error {
        let w = &self.workers[i];
        let (worker, reason) = w
            .failed
            .clone()
            .unwrap_or_else(|| (w.who.clone(), "failed".into()));
        Error::Worker { worker, reason }
    }
}

/// Starts one worker with piped stdio and a thread that keeps its stderr's tail.
fn start(task: &str, index: usize, command: &mut Command) -> io::Result<Worker> {
    let mut child = command.spawn()?;
    let (stdin, stdout, stderr) =
        match (child.stdin.take(), child.stdout.take(), child.stderr.take()) {
            (Some(i), Some(o), Some(e)) => (i, o, e),
            _ => {
                let _ = child.kill();
                let _ = child.wait();
                return Err(io::Error::other("the worker's pipes were not opened"));
            }
        };
    let tail = Arc::new(Mutex::new(Vec::new()));
    let sink = tail.clone();
    let stderr_thread = std::thread::Builder::new()
        .name(format!("dmc-worker-{index}-stderr"))
        .spawn(move || keep_tail(stderr, &sink));
    let stderr_thread = match stderr_thread {
        Ok(t) => t,
        Err(e) => {
            let _ = child.kill();
            let _ = child.wait();
            return Err(e);
        }
    };
    Ok(Worker {
        who: format!("{task} worker {index} (pid {})", child.id()),
        child,
        stdin: Some(stdin),
        stdout: BufReader::with_capacity(1 << 16, DeadlineReader::new(stdout)),
        stderr: tail,
        stderr_thread: Some(stderr_thread),
        failed: None,
    })
}

/// Reads `stderr` to its end, keeping the last [`STDERR_TAIL`] bytes in `tail`.
fn keep_tail(mut stderr: impl Read, tail: &Mutex<Vec<u8>>) {
    let mut chunk = [0u8; 1024];
    loop {
        match stderr.read(&mut chunk) {
            Ok(0) => return,
            Ok(n) => {
                let Ok(mut t) = tail.lock() else { return };
                t.extend_from_slice(&chunk[..n]);
                if t.len() > STDERR_TAIL {
                    let cut = t.len() - STDERR_TAIL;
                    t.drain(..cut);
                }
            }
            Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
            Err(_) => return,
        }
    }
}

/// "its stderr ended with: …" (once the stderr thread has read to the end, or briefly
/// waited for).
fn stderr_tail(w: &mut Worker) -> String {
    let deadline = Instant::now() + Duration::from_millis(200);
    while w.stderr_thread.as_ref().is_some_and(|t| !t.is_finished()) && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(5));
    }
    let text = match w.stderr.lock() {
        Ok(t) => String::from_utf8_lossy(&t).trim().to_string(),
        Err(_) => String::new(),
    };
    if text.is_empty() {
        "it wrote nothing to stderr".into()
    } else {
        format!("its stderr ended with:\n{text}")
    }
}

/// Waits up to `grace` for `child` to exit, then kills it; reaps it either way and says
/// how it ended ("exited with exit status: 3", "exited with signal: 9 (SIGKILL)").
fn reap(child: &mut Child, grace: Duration) -> String {
    let deadline = Instant::now() + grace;
    loop {
        match child.try_wait() {
            Ok(Some(status)) => return format!("exited with {status}"),
            Ok(None) if Instant::now() < deadline => std::thread::sleep(Duration::from_millis(5)),
            Ok(None) => {
                let _ = child.kill();
                return match child.wait() {
                    Ok(_) => "was still running and has been killed".into(),
                    Err(e) => format!("was still running; killing it failed: {e}"),
                };
            }
            Err(e) => return format!("could not be waited for: {e}"),
        }
    }
}

/// One llvmpipe rasterizer thread per worker once the workers fill the cores, unless the
/// caller chose (in our environment or on `command`). llvmpipe otherwise starts one
/// rasterizer thread per core in every process: with a worker per core, that is n × cores
/// threads fighting for the same cores, where each process's own frames already keep one
/// core busy. With fewer workers than cores, the extra threads use the idle cores.
fn set_rasterizer_threads(command: &mut Command, n: usize) {
    const VAR: &str = "LP_NUM_THREADS";
    let chosen = std::env::var_os(VAR).is_some() || command.get_envs().any(|(k, _)| k == VAR);
    let cores = std::thread::available_parallelism().map_or(1, |c| c.get());
    if !chosen && n >= cores {
        command.env(VAR, "1");
    }
}

/// Workers render with this process's GL backend when it has one loaded (chosen in code with
/// `mujoco::gl::init`); otherwise they inherit `D3RQ_GL` like any variable.
fn pass_gl_backend(command: &mut Command) {
    let var = mujoco::gl::GL_ENV;
    let chosen = command.get_envs().any(|(k, _)| k == var);
    if let (false, Some(backend)) = (chosen, mujoco::gl::loaded_backend()) {
        command.env(var, backend.choice().name());
    }
}

/// Reads one reply into `obs`: the step's result, or the env's error.
fn read_reply(r: &mut impl Read, obs: &mut [u8], who: &str) -> io::Result<Result<StepResult>> {
    wire::read_magic(r, wire::REPLY_MAGIC)?;
    match wire::read_u8(r)? {
        wire::STATUS_OK => {
            let reward = wire::read_f64(r)?;
            let discount = wire::read_f64(r)?;
            let last = match wire::read_u8(r)? {
                0 => false,
                1 => true,
                b => return Err(wire::invalid(format!("'last' is {b}, not 0 or 1"))),
            };
            let n = wire::read_u32(r)? as usize;
            if n != obs.len() {
                return Err(wire::invalid(format!(
                    "an observation of {n} bytes, expected {}",
                    obs.len()
                )));
            }
            r.read_exact(obs)?;
            Ok(Ok(StepResult {
                reward,
                discount,
                last,
            }))
        }
        wire::STATUS_ERROR => Ok(Err(wire::read_error(r, who)?)),
        s => Err(wire::invalid(format!("unknown reply status {s}"))),
    }
}

impl Drop for Processes {
    fn drop(&mut self) {
        // Ask every worker to stop, then give them a moment together, then kill the rest.
        for w in &mut self.workers {
            if let Some(mut stdin) = w.stdin.take() {
                let _ = stdin.write_all(&[wire::CMD_SHUTDOWN]);
            }
        }
        let deadline = Instant::now() + SHUTDOWN_GRACE;
        for w in &mut self.workers {
            let left = deadline.saturating_duration_since(Instant::now());
            reap(&mut w.child, left);
        }
    }
}
