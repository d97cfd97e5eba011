//! One trainer per run directory: `trainer train` (new or `--resume`) holds an exclusive
//! `flock` on `DIR/.lock` while it writes the run, so a second `--resume` of the same run is
//! refused (naming the holder's pid) instead of interleaving its logs and checkpoints with the
//! first's. The kernel drops a `flock` when its process ends, however it ends, so the lock
//! never outlives its holder, and a lock file left by a killed trainer blocks nothing.

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, Write};
use std::os::fd::AsRawFd;
use std::path::{Path, PathBuf};

/// The lock file in a run directory.
pub const LOCK_FILE: &str = ".lock";

/// Why a run directory could not be locked.
#[derive(Debug, thiserror::Error)]
pub enum LockError {
    /// Another process holds it.
    #[error(
        "run {dir} is in use by another trainer ({holder}), which is writing it now; wait for it \
         to finish, or stop it ({stop}) and resume then; for a second run of the same settings, \
         start a new one (without --resume)"
    )]
    Held {
        /// The run directory.
        dir: PathBuf,
        /// Who holds it: `pid N`, as its lock file says.
        holder: String,
        /// How to stop it.
        stop: String,
    },
    /// The lock file could not be opened or locked.
    #[error("cannot lock run {}: {source}", path.display())]
    Io {
        /// The lock file.
        path: PathBuf,
        /// The error.
        #[source]
        source: std::io::Error,
    },
}

/// The exclusive lock on a run directory, released when dropped (or when the process ends).
#[derive(Debug)]
pub struct RunLock {
    _file: File,
}

impl RunLock {
    /// Locks `dir` (which must exist), writing this process's pid into its lock file.
    pub fn acquire(dir: &Path) -> Result<RunLock, LockError> {
        let path = dir.join(LOCK_FILE);
        let io = |source| LockError::Io {
            path: path.clone(),
            source,
        };
        // Not truncated on open: the holder's pid stays readable for the refusal.
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(io)?;
        // SAFETY: flock only reads the descriptor number, which `file` keeps open for the
        // call; LOCK_NB makes it return at once instead of blocking.
        let rc = unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) };
        if rc != 0 {
            let e = std::io::Error::last_os_error();
            if e.raw_os_error() != Some(libc::EWOULDBLOCK) {
                return Err(io(e));
            }
            let mut text = String::new();
            let _ = file.read_to_string(&mut text);
            let pid = text
                .lines()
                .find_map(|l| l.strip_prefix("pid "))
                .and_then(|p| p.trim().parse::<u32>().ok());
            return Err(LockError::Held {
                dir: dir.to_path_buf(),
                holder: pid.map_or_else(
                    || "its pid is not written yet".into(),
                    |p| format!("pid {p}"),
                ),
                stop: pid.map_or_else(
                    || "Ctrl-C in its terminal".into(),
                    |p| format!("`kill -TERM {p}`: it stops with a checkpoint"),
                ),
            });
        }
        file.set_len(0)
            .and_then(|()| file.rewind())
            .and_then(|()| {
                writeln!(
                    file,
                    "pid {}\n# held by the trainer writing this run; the kernel releases it when \
                     that process ends",
                    std::process::id()
                )
            })
            .and_then(|()| file.flush())
            .map_err(io)?;
        Ok(RunLock { _file: file })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_lock_is_refused_naming_the_holder_and_freed_on_drop() {
        let dir = std::env::temp_dir().join(format!("d3rq-run-lock-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        // A stale file from a killed process (no one holds its flock) blocks nothing.
        std::fs::write(dir.join(LOCK_FILE), "pid 999999\n").unwrap();
        let first = RunLock::acquire(&dir).unwrap();
        // flock locks belong to the open file: a second open in this process conflicts too.
        let e = RunLock::acquire(&dir).unwrap_err().to_string();
        let me = std::process::id();
        assert!(
            e.contains(&format!("pid {me}")) && e.contains(&format!("kill -TERM {me}")),
            "{e}"
        );
        drop(first);
        let again = RunLock::acquire(&dir);
        assert!(again.is_ok(), "{again:?}");
        drop(again);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
