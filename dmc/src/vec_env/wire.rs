//! The byte format between a [`VecPixelEnv`](crate::VecPixelEnv) and its worker processes
//! (see [`crate::worker`] for the message sequence). Little-endian throughout; strings
//! and byte strings are a `u32` length then the bytes. Reading checks every length
//! against a bound, so a peer writing garbage gives an error, never a huge allocation.

use std::io::{self, Read};
use std::path::PathBuf;

use crate::error::Error;
use crate::pixel_env::{Look, PixelOptions};

/// The protocol version in the hello; a worker refuses any other.
pub const PROTOCOL_VERSION: u32 = 1;

/// Opens the hello (parent → worker).
pub(crate) const HELLO_MAGIC: [u8; 4] = *b"DMCW";
/// Opens every reply (worker → parent), so output that is not ours is caught at once.
pub(crate) const REPLY_MAGIC: [u8; 4] = *b"DMCR";

/// Command tags (parent → worker).
pub(crate) const CMD_RESET: u8 = 1;
pub(crate) const CMD_STEP: u8 = 2;
pub(crate) const CMD_SHUTDOWN: u8 = 3;

/// Reply status bytes (after [`REPLY_MAGIC`]).
pub(crate) const STATUS_OK: u8 = 0;
pub(crate) const STATUS_ERROR: u8 = 1;

/// The longest string either side accepts (error messages, task names, paths).
const MAX_STRING: u32 = 1 << 20;
/// The most action values a step may carry (far above any task's actuators).
pub(crate) const MAX_ACTION: u32 = 1 << 16;

/// Error kinds on the wire: the variants a worker's env can return that the parent
/// rebuilds as themselves, so both backends give the same error for the same cause.
const ERR_BAD_ACTION: u8 = 0;
const ERR_PHYSICS: u8 = 1;
const ERR_RESET: u8 = 2;
const ERR_UNKNOWN_TASK: u8 = 3;
const ERR_MODEL_NOT_FOUND: u8 = 4;
const ERR_OTHER: u8 = 255;

/// What the parent tells a new worker.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Hello {
    pub version: u32,
    pub task: String,
    pub xml_dir: PathBuf,
    pub options: PixelOptions,
}

pub(crate) fn put_u32(buf: &mut Vec<u8>, v: u32) {
    buf.extend_from_slice(&v.to_le_bytes());
}

pub(crate) fn put_f64(buf: &mut Vec<u8>, v: f64) {
    buf.extend_from_slice(&v.to_le_bytes());
}

/// A length that must fit the wire's `u32`.
pub(crate) fn wire_len(what: &str, n: usize) -> io::Result<u32> {
    u32::try_from(n).map_err(|_| invalid(format!("{what} is {n}, more than a u32 holds")))
}

pub(crate) fn put_bytes(buf: &mut Vec<u8>, b: &[u8]) -> io::Result<()> {
    put_u32(buf, wire_len("a string's length", b.len())?);
    buf.extend_from_slice(b);
    Ok(())
}

pub(crate) fn invalid(msg: impl Into<String>) -> io::Error {
    io::Error::new(io::ErrorKind::InvalidData, msg.into())
}

pub(crate) fn read_u8(r: &mut impl Read) -> io::Result<u8> {
    let mut b = [0u8; 1];
    r.read_exact(&mut b)?;
    Ok(b[0])
}

pub(crate) fn read_u32(r: &mut impl Read) -> io::Result<u32> {
    let mut b = [0u8; 4];
    r.read_exact(&mut b)?;
    Ok(u32::from_le_bytes(b))
}

pub(crate) fn read_f64(r: &mut impl Read) -> io::Result<f64> {
    let mut b = [0u8; 8];
    r.read_exact(&mut b)?;
    Ok(f64::from_le_bytes(b))
}

pub(crate) fn read_bytes(r: &mut impl Read) -> io::Result<Vec<u8>> {
    let n = read_u32(r)?;
    if n > MAX_STRING {
        return Err(invalid(format!(
            "a string of {n} bytes announced (at most {MAX_STRING})"
        )));
    }
    let mut b = vec![0u8; n as usize];
    r.read_exact(&mut b)?;
    Ok(b)
}

pub(crate) fn read_string(r: &mut impl Read) -> io::Result<String> {
    String::from_utf8(read_bytes(r)?).map_err(|_| invalid("a string that is not UTF-8"))
}

/// Reads the 4-byte magic `expected`, naming what arrived instead.
pub(crate) fn read_magic(r: &mut impl Read, expected: [u8; 4]) -> io::Result<()> {
    let mut got = [0u8; 4];
    r.read_exact(&mut got)?;
    if got == expected {
        Ok(())
    } else {
        Err(invalid(format!(
            "expected the marker {:?}, got {:?}",
            String::from_utf8_lossy(&expected),
            String::from_utf8_lossy(&got)
        )))
    }
}

#[cfg(unix)]
fn path_bytes(p: &std::path::Path) -> io::Result<&[u8]> {
    use std::os::unix::ffi::OsStrExt;
    Ok(p.as_os_str().as_bytes())
}

#[cfg(not(unix))]
fn path_bytes(p: &std::path::Path) -> io::Result<&[u8]> {
    p.to_str()
        .map(str::as_bytes)
        .ok_or_else(|| invalid(format!("the path {} is not UTF-8", p.display())))
}

#[cfg(unix)]
fn bytes_path(b: Vec<u8>) -> io::Result<PathBuf> {
    use std::os::unix::ffi::OsStringExt;
    Ok(PathBuf::from(std::ffi::OsString::from_vec(b)))
}

#[cfg(not(unix))]
fn bytes_path(b: Vec<u8>) -> io::Result<PathBuf> {
    String::from_utf8(b)
        .map(PathBuf::from)
        .map_err(|_| invalid("a path that is not UTF-8"))
}

fn look_byte(look: Look) -> u8 {
    match look {
        Look::DmControl => 0,
        Look::NoShadows => 1,
        Look::Fast => 2,
    }
}

fn byte_look(b: u8) -> io::Result<Look> {
    match b {
        0 => Ok(Look::DmControl),
        1 => Ok(Look::NoShadows),
        2 => Ok(Look::Fast),
        _ => Err(invalid(format!("unknown look {b}"))),
    }
}

impl Hello {
    /// `HELLO_MAGIC, version, task, xml_dir, size, frame_stack, action_repeat, look,
    /// has_camera (u8), camera (u32)`.
    pub fn encode(&self, buf: &mut Vec<u8>) -> io::Result<()> {
        let o = &self.options;
        buf.extend_from_slice(&HELLO_MAGIC);
        put_u32(buf, self.version);
        put_bytes(buf, self.task.as_bytes())?;
        put_bytes(buf, path_bytes(&self.xml_dir)?)?;
        put_u32(buf, o.size);
        put_u32(buf, wire_len("frame_stack", o.frame_stack)?);
        put_u32(buf, wire_len("action_repeat", o.action_repeat)?);
        buf.push(look_byte(o.look));
        buf.push(o.camera.is_some() as u8);
        put_u32(buf, wire_len("camera", o.camera.unwrap_or(0))?);
        Ok(())
    }

    /// Reads the magic and the version; the rest only if the version is `expected`
    /// (a hello of another version may be laid out differently). Returns the version
    /// seen when it differs.
    pub fn decode(r: &mut impl Read, expected: u32) -> io::Result<Result<Hello, u32>> {
        read_magic(r, HELLO_MAGIC)?;
        let version = read_u32(r)?;
        if version != expected {
            return Ok(Err(version));
        }
        let task = read_string(r)?;
        let xml_dir = bytes_path(read_bytes(r)?)?;
        let size = read_u32(r)?;
        let frame_stack = read_u32(r)? as usize;
        let action_repeat = read_u32(r)? as usize;
        let look = byte_look(read_u8(r)?)?;
        let has_camera = read_u8(r)?;
        let camera = read_u32(r)? as usize;
        Ok(Ok(Hello {
            version,
            task,
            xml_dir,
            options: PixelOptions {
                size,
                frame_stack,
                action_repeat,
                look,
                camera: (has_camera != 0).then_some(camera),
            },
        }))
    }
}

/// Appends an error reply: `REPLY_MAGIC, STATUS_ERROR, kind, fields`.
pub(crate) fn put_error_reply(buf: &mut Vec<u8>, e: &Error) -> io::Result<()> {
    buf.extend_from_slice(&REPLY_MAGIC);
    buf.push(STATUS_ERROR);
    match e {
        Error::BadAction { task, reason } => {
            buf.push(ERR_BAD_ACTION);
            put_bytes(buf, task.as_bytes())?;
            put_bytes(buf, reason.as_bytes())?;
        }
        Error::Physics { warnings, time } => {
            buf.push(ERR_PHYSICS);
            put_bytes(buf, warnings.as_bytes())?;
            put_f64(buf, *time);
        }
        Error::Reset { task, reason } => {
            buf.push(ERR_RESET);
            put_bytes(buf, task.as_bytes())?;
            put_bytes(buf, reason.as_bytes())?;
        }
        Error::UnknownTask { name, known } => {
            buf.push(ERR_UNKNOWN_TASK);
            put_bytes(buf, name.as_bytes())?;
            put_bytes(buf, known.as_bytes())?;
        }
        Error::ModelNotFound { what, path } => {
            buf.push(ERR_MODEL_NOT_FOUND);
            put_bytes(buf, what.as_bytes())?;
            put_bytes(buf, path.as_bytes())?;
        }
        other => {
            buf.push(ERR_OTHER);
            put_bytes(buf, other.to_string().as_bytes())?;
        }
    }
    Ok(())
}

/// Reads the body of an error reply (after the status byte). Kinds without a variant of
/// their own come back as [`Error::Worker`] naming `who`, with the worker's message.
pub(crate) fn read_error(r: &mut impl Read, who: &str) -> io::Result<Error> {
    Ok(match read_u8(r)? {
        ERR_BAD_ACTION => Error::BadAction {
            task: read_string(r)?,
            reason: read_string(r)?,
        },
        ERR_PHYSICS => Error::Physics {
            warnings: read_string(r)?,
            time: read_f64(r)?,
        },
        ERR_RESET => Error::Reset {
            task: read_string(r)?,
            reason: read_string(r)?,
        },
        ERR_UNKNOWN_TASK => Error::UnknownTask {
            name: read_string(r)?,
            known: read_string(r)?,
        },
        ERR_MODEL_NOT_FOUND => Error::ModelNotFound {
            what: read_string(r)?,
            path: read_string(r)?,
        },
        ERR_OTHER => Error::Worker {
            worker: who.to_string(),
            reason: read_string(r)?,
        },
        k => return Err(invalid(format!("unknown error kind {k}"))),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hello_round_trips() {
        let hello = Hello {
            version: 7,
            task: "quadruped_walk".into(),
            xml_dir: PathBuf::from("/some/xml dir"),
            options: PixelOptions {
                size: 64,
                frame_stack: 2,
                action_repeat: 4,
                look: Look::NoShadows,
                camera: Some(2),
            },
        };
        let mut buf = Vec::new();
        hello.encode(&mut buf).unwrap();
        assert_eq!(Hello::decode(&mut &buf[..], 7).unwrap().unwrap(), hello);
        assert_eq!(Hello::decode(&mut &buf[..], 8).unwrap().unwrap_err(), 7);
        // Every truncation is an error, not a panic or a default.
        for cut in 0..buf.len() {
            assert!(Hello::decode(&mut &buf[..cut], 7).is_err(), "cut at {cut}");
        }
    }

    #[test]
    fn errors_round_trip_as_themselves() {
        let cases = [
            Error::BadAction {
                task: "t".into(),
                reason: "action[0] is NaN".into(),
            },
            Error::Physics {
                warnings: "BadQacc".into(),
                time: 1.25,
            },
        ];
        for e in cases {
            let mut buf = Vec::new();
            put_error_reply(&mut buf, &e).unwrap();
            let mut r = &buf[..];
            read_magic(&mut r, REPLY_MAGIC).unwrap();
            assert_eq!(read_u8(&mut r).unwrap(), STATUS_ERROR);
            let back = read_error(&mut r, "w").unwrap();
            assert_eq!(back.to_string(), e.to_string());
            assert!(r.is_empty());
        }
    }

    #[test]
    fn garbage_lengths_are_refused() {
        let mut buf = Vec::new();
        put_u32(&mut buf, u32::MAX);
        assert!(read_bytes(&mut &buf[..]).is_err());
        assert!(read_magic(&mut &b"Usage: dmc"[..], REPLY_MAGIC).is_err());
    }
}
