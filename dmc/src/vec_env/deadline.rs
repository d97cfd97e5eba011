//! A pipe reader with a deadline: a worker that hangs without exiting (deadlocked, stopped,
//! stuck in the GL driver) becomes a timeout error instead of a read that never returns.

use std::io::{self, Read};
use std::os::fd::AsRawFd;
use std::time::{Duration, Instant};

/// Reads from `inner`, waiting at most until the deadline for bytes to arrive.
pub(crate) struct DeadlineReader<R> {
    inner: R,
    deadline: Option<Instant>,
    /// How long the current deadline allowed, for the error message.
    allowed: Duration,
}

impl<R: Read + AsRawFd> DeadlineReader<R> {
    /// A reader without a deadline (set one with [`DeadlineReader::wait_at_most`]).
    pub fn new(inner: R) -> Self {
        DeadlineReader {
            inner,
            deadline: None,
            allowed: Duration::ZERO,
        }
    }

    /// Reads from now on fail with [`io::ErrorKind::TimedOut`] once `timeout` has passed.
    pub fn wait_at_most(&mut self, timeout: Duration) {
        self.deadline = Instant::now().checked_add(timeout);
        self.allowed = timeout;
    }

    /// Waits until the pipe has bytes (or is closed), or the deadline passes.
    fn wait_readable(&self) -> io::Result<()> {
        let Some(deadline) = self.deadline else {
            return Ok(());
        };
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return Err(io::Error::new(
                    io::ErrorKind::TimedOut,
                    format!(
                        "no reply within {:?}: the process is alive but hangs",
                        self.allowed
                    ),
                ));
            }
            let mut pfd = libc::pollfd {
                fd: self.inner.as_raw_fd(),
                events: libc::POLLIN,
                revents: 0,
            };
            // Round up so a sub-millisecond remainder still waits rather than spinning.
            let ms = left.as_millis().saturating_add(1).min(i32::MAX as u128) as i32;
            // SAFETY: `pfd` is one valid pollfd for the duration of the call, and the count is 1.
            let ready = unsafe { libc::poll(&mut pfd, 1, ms) };
            match ready {
                // Readable, closed (POLLHUP) or in error: the read itself says which.
                n if n > 0 => return Ok(()),
                0 => continue, // timed out: the loop reports it
                _ => {
                    let e = io::Error::last_os_error();
                    if e.kind() != io::ErrorKind::Interrupted {
                        return Err(e);
                    }
                }
            }
        }
    }
}

impl<R: Read + AsRawFd> Read for DeadlineReader<R> {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        self.wait_readable()?;
        self.inner.read(buf)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;
    use std::os::unix::net::UnixStream;

    #[test]
    fn bytes_that_arrive_are_read_and_silence_times_out() {
        let (mut tx, rx) = UnixStream::pair().unwrap();
        let mut r = DeadlineReader::new(rx);
        r.wait_at_most(Duration::from_secs(5));
        tx.write_all(b"abc").unwrap();
        let mut got = [0u8; 3];
        r.read_exact(&mut got).unwrap();
        assert_eq!(&got, b"abc");

        r.wait_at_most(Duration::from_millis(200));
        let started = Instant::now();
        let err = r.read(&mut got).unwrap_err();
        assert_eq!(err.kind(), io::ErrorKind::TimedOut);
        assert!(err.to_string().contains("no reply within 200ms"), "{err}");
        assert!(started.elapsed() >= Duration::from_millis(200));
    }

    #[test]
    fn a_closed_pipe_is_an_end_of_file_not_a_timeout() {
        let (tx, rx) = UnixStream::pair().unwrap();
        drop(tx);
        let mut r = DeadlineReader::new(rx);
        r.wait_at_most(Duration::from_secs(5));
        let mut got = [0u8; 1];
        assert_eq!(r.read(&mut got).unwrap(), 0);
    }
}
