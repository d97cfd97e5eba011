//! The file container of checkpoints and saved replays: a header (magic, format version,
//! payload length, CRC-32 of the payload) before the payload, so a truncated or corrupted file is
//! recognised before anything is parsed, with an error naming the file and what to do.
//!
//! ```text
//! offset 0   8 bytes  magic (b"D3RQCKPT" or b"D3RQRPLY")
//!        8   u32 LE   format version
//!       12   u64 LE   payload length
//!       20   u32 LE   CRC-32 (IEEE) of the payload
//!       24   payload
//! ```

use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use crate::fsio::{write_atomically, WriteError};

/// Header size in bytes.
pub const HEADER_LEN: u64 = 24;

/// Why a container could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ContainerError {
    /// Opening or reading failed.
    #[error("reading {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// Not this kind of file.
    #[error("{path} is not a {kind} file (its first bytes are not {magic:?}); pass the run directory's {kind} file")]
    Magic {
        /// The file.
        path: PathBuf,
        /// What was expected.
        kind: &'static str,
        /// Expected magic.
        magic: String,
    },
    /// A format this build does not read.
    #[error("{path}: format version {found}, this trainer reads version {expected}; use the trainer that wrote it")]
    Version {
        /// The file.
        path: PathBuf,
        /// Version in the file.
        found: u32,
        /// Version this build writes.
        expected: u32,
    },
    /// Shorter (or longer) than its header says.
    #[error(
        "{path} is truncated or damaged: its header promises {expected} bytes, the file has {actual}. \
         It was not written by a completed save; restore a copy or start a new run"
    )]
    Length {
        /// The file.
        path: PathBuf,
        /// Bytes the header promises.
        expected: u64,
        /// Bytes present.
        actual: u64,
    },
    /// The checksum does not match.
    #[error(
        "{path} is corrupt: CRC-32 of its {len} payload bytes is {actual:08x}, the header says \
         {expected:08x}; restore a copy or start a new run"
    )]
    Checksum {
        /// The file.
        path: PathBuf,
        /// Payload length.
        len: u64,
        /// Stored checksum.
        expected: u32,
        /// Computed checksum.
        actual: u32,
    },
    /// The payload parsed wrongly despite a good checksum (a bug or a foreign writer).
    #[error("{path}: {reason}")]
    Payload {
        /// The file.
        path: PathBuf,
        /// What was wrong.
        reason: String,
    },
}

/// The kind of a container: its magic and version.
#[derive(Debug, Clone, Copy)]
pub struct Kind {
    /// Human name ("checkpoint").
    pub name: &'static str,
    /// 8 magic bytes.
    pub magic: [u8; 8],
    /// Format version.
    pub version: u32,
}

/// Checkpoints.
pub const CHECKPOINT: Kind = Kind {
    name: "checkpoint",
    magic: *b"D3RQCKPT",
    version: 1,
};

/// Saved replays.
pub const REPLAY: Kind = Kind {
    name: "replay",
    magic: *b"D3RQRPLY",
    version: 1,
};

/// A writer that checksums what passes through it.
pub struct HashingWriter<'a, W: Write> {
    inner: &'a mut W,
    hasher: crc32fast::Hasher,
    written: u64,
}

impl<W: Write> Write for HashingWriter<'_, W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.hasher.update(&buf[..n]);
        self.written += n as u64;
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

/// Writes a container atomically; `fill` streams the payload.
pub fn write(
    path: &Path,
    kind: Kind,
    fill: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<(), WriteError> {
    write_atomically(path, |w| {
        w.write_all(&kind.magic)?;
        w.write_all(&kind.version.to_le_bytes())?;
        w.write_all(&[0u8; 12])?; // length and checksum, filled in below
        let mut hw = HashingWriter {
            inner: w,
            hasher: crc32fast::Hasher::new(),
            written: 0,
        };
        fill(&mut hw)?;
        let (len, crc) = (hw.written, hw.hasher.finalize());
        w.seek(SeekFrom::Start(12))?;
        w.write_all(&len.to_le_bytes())?;
        w.write_all(&crc.to_le_bytes())?;
        w.seek(SeekFrom::End(0))?;
        Ok(())
    })
}

/// A verified-length reader over a container's payload that checks the CRC at the end.
pub struct PayloadReader {
    path: PathBuf,
    reader: BufReader<File>,
    hasher: crc32fast::Hasher,
    remaining: u64,
    len: u64,
    expected_crc: u32,
}

impl PayloadReader {
    /// Opens `path`, checking magic, version and length against the file size.
    pub fn open(path: &Path, kind: Kind) -> Result<Self, ContainerError> {
        let io = |source| ContainerError::Io {
            path: path.to_path_buf(),
            source,
        };
        let file = File::open(path).map_err(io)?;
        let actual = file.metadata().map_err(io)?.len();
        let mut reader = BufReader::with_capacity(1 << 20, file);
        let mut header = [0u8; HEADER_LEN as usize];
        if actual < HEADER_LEN {
            let mut start = vec![0u8; actual as usize];
            reader.read_exact(&mut start).map_err(io)?;
            if !kind.magic.starts_with(&start) || start.is_empty() {
                return Err(ContainerError::Magic {
                    path: path.to_path_buf(),
                    kind: kind.name,
                    magic: String::from_utf8_lossy(&kind.magic).into_owned(),
                });
            }
            return Err(ContainerError::Length {
                path: path.to_path_buf(),
                expected: HEADER_LEN,
                actual,
            });
        }
        reader.read_exact(&mut header).map_err(io)?;
        if header[..8] != kind.magic {
            return Err(ContainerError::Magic {
                path: path.to_path_buf(),
                kind: kind.name,
                magic: String::from_utf8_lossy(&kind.magic).into_owned(),
            });
        }
        let u32_at =
            |i: usize| u32::from_le_bytes([header[i], header[i + 1], header[i + 2], header[i + 3]]);
        let version = u32_at(8);
        if version != kind.version {
            return Err(ContainerError::Version {
                path: path.to_path_buf(),
                found: version,
                expected: kind.version,
            });
        }
        let mut len_bytes = [0u8; 8];
        len_bytes.copy_from_slice(&header[12..20]);
        let len = u64::from_le_bytes(len_bytes);
        let expected_crc = u32_at(20);
        if HEADER_LEN.checked_add(len) != Some(actual) {
            return Err(ContainerError::Length {
                path: path.to_path_buf(),
                expected: HEADER_LEN.saturating_add(len),
                actual,
            });
        }
        Ok(Self {
            path: path.to_path_buf(),
            reader,
            hasher: crc32fast::Hasher::new(),
            remaining: len,
            len,
            expected_crc,
        })
    }

    /// Payload bytes not yet read.
    pub fn remaining(&self) -> u64 {
        self.remaining
    }

    /// The file being read.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Reads exactly `buf.len()` payload bytes.
    pub fn read_exact(&mut self, buf: &mut [u8]) -> Result<(), ContainerError> {
        if buf.len() as u64 > self.remaining {
            return Err(self.payload_error(format!(
                "payload ends {} bytes early",
                buf.len() as u64 - self.remaining
            )));
        }
        self.reader
            .read_exact(buf)
            .map_err(|source| ContainerError::Io {
                path: self.path.clone(),
                source,
            })?;
        self.hasher.update(buf);
        self.remaining -= buf.len() as u64;
        Ok(())
    }

    /// Reads the rest of the payload.
    pub fn read_to_end(&mut self) -> Result<Vec<u8>, ContainerError> {
        let mut buf = vec![0u8; self.remaining as usize];
        self.read_exact(&mut buf)?;
        Ok(buf)
    }

    /// Checks that the whole payload was read and its CRC matches.
    pub fn finish(self) -> Result<(), ContainerError> {
        if self.remaining != 0 {
            return Err(self.payload_error(format!("{} unread payload bytes", self.remaining)));
        }
        let actual = self.hasher.finalize();
        if actual != self.expected_crc {
            return Err(ContainerError::Checksum {
                path: self.path,
                len: self.len,
                expected: self.expected_crc,
                actual,
            });
        }
        Ok(())
    }

    /// An error about the payload's content.
    pub fn payload_error(&self, reason: String) -> ContainerError {
        ContainerError::Payload {
            path: self.path.clone(),
            reason,
        }
    }
}

/// Reads and verifies a whole payload.
pub fn read(path: &Path, kind: Kind) -> Result<Vec<u8>, ContainerError> {
    let mut r = PayloadReader::open(path, kind)?;
    let payload = r.read_to_end()?;
    r.finish()?;
    Ok(payload)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("d3rq-container-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir.join(name)
    }

    #[test]
    fn round_trip_and_every_kind_of_damage_is_named() {
        let path = tmp("c.d3rq");
        let payload: Vec<u8> = (0..10_000u32).map(|i| (i * 7 % 251) as u8).collect();
        write(&path, CHECKPOINT, |w| w.write_all(&payload)).unwrap();
        assert_eq!(read(&path, CHECKPOINT).unwrap(), payload);

        let bytes = std::fs::read(&path).unwrap();
        // Truncated anywhere: header or payload.
        for cut in [0usize, 5, 23, 24, 5000, bytes.len() - 1] {
            std::fs::write(&path, &bytes[..cut]).unwrap();
            let e = read(&path, CHECKPOINT).unwrap_err();
            let text = e.to_string();
            assert!(
                matches!(
                    e,
                    ContainerError::Length { .. } | ContainerError::Magic { .. }
                ),
                "cut {cut}: {text}"
            );
            assert!(text.contains("c.d3rq"), "{text}");
        }
        // One flipped payload byte.
        let mut flipped = bytes.clone();
        flipped[1000] ^= 0x40;
        std::fs::write(&path, &flipped).unwrap();
        let e = read(&path, CHECKPOINT).unwrap_err();
        assert!(matches!(e, ContainerError::Checksum { .. }), "{e}");
        assert!(e.to_string().contains("corrupt"));
        // Wrong kind and wrong version.
        std::fs::write(&path, &bytes).unwrap();
        assert!(matches!(
            read(&path, REPLAY),
            Err(ContainerError::Magic { .. })
        ));
        let mut newer = bytes.clone();
        newer[8] = 9;
        std::fs::write(&path, &newer).unwrap();
        assert!(matches!(
            read(&path, CHECKPOINT),
            Err(ContainerError::Version { found: 9, .. })
        ));
        std::fs::remove_file(&path).unwrap();
        let e = read(&path, CHECKPOINT).unwrap_err();
        assert!(matches!(e, ContainerError::Io { .. }));
        let _ = std::fs::remove_dir_all(path.parent().unwrap());
    }
}
