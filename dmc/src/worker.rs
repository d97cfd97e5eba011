//! The worker process of [`VecPixelEnv::spawn_processes`](crate::VecPixelEnv::spawn_processes):
//! one [`PixelEnv`] served over a pipe pair (the child's stdin and stdout).
//!
//! Why processes: Mesa's llvmpipe has one rasterizer per screen, and OSMesa has one screen
//! per process, so GL contexts on many threads of one process rasterize one at a time.
//! A process per env gives each its own screen, and frames/s grow with the workers.
//!
//! # Protocol (version [`PROTOCOL_VERSION`], little-endian)
//! Strings are a `u32` byte length then the bytes.
//! 1. Parent → worker, the hello: `"DMCW"`, `u32` version, task name, XML folder,
//!    `u32` size, `u32` frame_stack, `u32` action_repeat, `u8` look (0 dm_control,
//!    1 no shadows, 2 fast), `u8` has camera, `u32` camera.
//! 2. Worker → parent: `"DMCR"`, `u8` status 0, `u32` version, `u32` observation length,
//!    `u32` action length — or an error reply (below) when the version differs or the
//!    env cannot be built; the worker then exits.
//! 3. Then commands, each answered by one reply:
//!    - reset: `u8` 1, `u8` has seed, `u32` seed;
//!    - step: `u8` 2, `u32` n, `n × f32` action (in [-1, 1]);
//!    - shutdown: `u8` 3 (no reply; the worker returns). End of input does the same.
//!
//!    Replies: `"DMCR"`, `u8` status 0, `f64` reward, `f64` discount, `u8` last, `u32` n,
//!    `n` observation bytes; or `"DMCR"`, `u8` status 1, `u8` error kind and its fields
//!    (bad action, physics, reset, unknown task, model not found: the [`Error`] variant's
//!    fields; 255: a message). After an error reply the env is still served: a bad action
//!    changes nothing, and a physics error asks for a reset, as in-process.

use std::io::{self, BufReader, BufWriter, Read, Write};

use crate::error::Error;
use crate::pixel_env::PixelEnv;
use crate::vec_env::wire::{self, Hello};

/// The protocol version in the hello (defined with the messages); a worker refuses any other.
pub use crate::vec_env::wire::PROTOCOL_VERSION;

/// Why [`serve`] stopped early.
#[derive(Debug, thiserror::Error)]
pub enum WorkerError {
    /// Reading a command or writing a reply failed, or the input is not the protocol
    /// (the parent went away, or something else is writing to the worker's stdin).
    #[error("dmc worker: pipe to the parent env: {0}")]
    Io(#[from] io::Error),
    /// The parent speaks another protocol version: run the same build of `dmc` on both
    /// sides.
    #[error("dmc worker: the parent speaks protocol version {got}, this worker {expected}; run the worker from the same build as the parent")]
    Version {
        /// The version in the hello.
        got: u32,
        /// [`PROTOCOL_VERSION`].
        expected: u32,
    },
    /// The env could not be built (unknown task, missing model, no GL context).
    #[error("dmc worker: {0}")]
    Env(#[from] Error),
}

/// Serves one pixel env: reads the hello from `input`, builds the env, answers commands
/// until a shutdown or the end of `input`. A program (such as `dmc worker`) calls this
/// with its stdin and stdout, and must write nothing else to stdout.
pub fn serve(input: impl Read, output: impl Write) -> Result<(), WorkerError> {
    let mut input = BufReader::new(input);
    let mut out = BufWriter::new(output);
    let mut buf = Vec::new();
    let hello = match Hello::decode(&mut input, PROTOCOL_VERSION)? {
        Ok(hello) => hello,
        Err(got) => {
            let e = WorkerError::Version {
                got,
                expected: PROTOCOL_VERSION,
            };
            send_error(
                &mut out,
                &mut buf,
                &Error::Worker {
                    worker: "dmc worker".into(),
                    reason: e.to_string(),
                },
            )?;
            return Err(e);
        }
    };
    let built = crate::suite::get(&hello.task)
        .and_then(|def| PixelEnv::new(def, &hello.xml_dir, hello.options.clone()));
    let mut env = match built {
        Ok(env) => env,
        Err(e) => {
            send_error(&mut out, &mut buf, &e)?;
            return Err(e.into());
        }
    };
    let obs_len = env.observation().len();
    buf.extend_from_slice(&wire::REPLY_MAGIC);
    buf.push(wire::STATUS_OK);
    wire::put_u32(&mut buf, PROTOCOL_VERSION);
    wire::put_u32(&mut buf, wire::wire_len("the observation length", obs_len)?);
    wire::put_u32(
        &mut buf,
        wire::wire_len("the action length", env.action_len())?,
    );
    out.write_all(&buf)?;
    out.flush()?;

    let mut action: Vec<f32> = Vec::with_capacity(env.action_len());
    let mut action_bytes: Vec<u8> = Vec::with_capacity(4 * env.action_len());
    loop {
        let Some(tag) = read_tag(&mut input)? else {
            return Ok(()); // the parent closed our input
        };
        let result = match tag {
            wire::CMD_RESET => {
                let has_seed = wire::read_u8(&mut input)?;
                let seed = wire::read_u32(&mut input)?;
                env.reset((has_seed != 0).then_some(seed))
                    .map(|s| (s.reward, s.discount, s.last))
            }
            wire::CMD_STEP => {
                let n = wire::read_u32(&mut input)?;
                if n > wire::MAX_ACTION {
                    return Err(wire::invalid(format!("a step of {n} action values")).into());
                }
                action_bytes.resize(4 * n as usize, 0);
                input.read_exact(&mut action_bytes)?;
                action.clear();
                action.extend(
                    action_bytes
                        .chunks_exact(4)
                        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])),
                );
                env.step(&action).map(|s| (s.reward, s.discount, s.last))
            }
            wire::CMD_SHUTDOWN => return Ok(()),
            other => return Err(wire::invalid(format!("unknown command {other}")).into()),
        };
        match result {
            Ok((reward, discount, last)) => {
                buf.clear();
                buf.extend_from_slice(&wire::REPLY_MAGIC);
                buf.push(wire::STATUS_OK);
                wire::put_f64(&mut buf, reward);
                wire::put_f64(&mut buf, discount);
                buf.push(last as u8);
                wire::put_u32(&mut buf, obs_len as u32);
                out.write_all(&buf)?;
                out.write_all(env.observation())?;
                out.flush()?;
            }
            Err(e) => send_error(&mut out, &mut buf, &e)?,
        }
    }
}

fn send_error(out: &mut impl Write, buf: &mut Vec<u8>, e: &Error) -> io::Result<()> {
    buf.clear();
    wire::put_error_reply(buf, e)?;
    out.write_all(buf)?;
    out.flush()
}

/// The next command's tag, or `None` at a clean end of input.
fn read_tag(r: &mut impl Read) -> io::Result<Option<u8>> {
    let mut b = [0u8; 1];
    loop {
        match r.read(&mut b) {
            Ok(0) => return Ok(None),
            Ok(_) => return Ok(Some(b[0])),
            Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(e),
        }
    }
}
