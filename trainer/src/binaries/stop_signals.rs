//! Ctrl-C, SIGTERM and SIGHUP end `trainer train` at its next step with a checkpoint of where
//! it is ([`crate::train::StopRequest`]); a second one quits at once, losing only what came
//! after the last checkpoint (as SIGKILL would).
//!
//! Commands without a run to keep (`export`, `compare`, `actor`) end at the first signal
//! instead ([`quit_on_signal`]). Either way the temporary files being written are removed
//! before the process ends ([`crate::temp_file`]): `_exit` runs no destructor.
//!
//! A signal this process inherited as ignored stays ignored: `nohup` ignores SIGHUP and a
//! script's background job (`trainer train … &`) SIGINT, and taking them over would stop runs
//! their user meant to keep running.

use std::sync::atomic::{AtomicI32, Ordering};

use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
use signal_hook::iterator::Signals;

use crate::temp_file;
use crate::train::StopRequest;

/// Why the signals cannot be watched.
#[derive(Debug, thiserror::Error)]
pub enum SignalError {
    /// The handlers could not be installed.
    #[error("cannot watch for Ctrl-C and SIGTERM: {0}")]
    Watch(std::io::Error),
    /// The thread that waits for them could not start.
    #[error("cannot start the thread that watches for Ctrl-C: {0}")]
    Thread(std::io::Error),
}

/// The signals that stop a run.
const STOP_SIGNALS: [i32; 3] = [SIGINT, SIGTERM, SIGHUP];

/// The first stop signal received (0: none yet).
static RECEIVED: AtomicI32 = AtomicI32::new(0);

/// Starts a thread that turns the first stop signal into `stop.request()` and a second one
/// into an exit.
pub fn install(stop: &StopRequest) -> Result<(), SignalError> {
    let watched: Vec<i32> = STOP_SIGNALS
        .into_iter()
        .filter(|&s| !inherited_as_ignored(s))
        .collect();
    let mut signals = Signals::new(&watched).map_err(SignalError::Watch)?;
    let stop = stop.clone();
    std::thread::Builder::new()
        .name("stop-signals".into())
        .spawn(move || {
            for signal in signals.forever() {
                let first = RECEIVED
                    .compare_exchange(0, signal, Ordering::SeqCst, Ordering::SeqCst)
                    .is_ok();
                if first {
                    stop.request();
                    eprintln!(
                        "\n{}: stopping at the next step with a checkpoint (an evaluation in \
                         progress finishes first); send it again to quit at once, losing what \
                         came after the last checkpoint",
                        name(signal)
                    );
                } else {
                    eprintln!("\n{}: quitting without a checkpoint", name(signal));
                    let _cleanup = temp_file::remove_all_for_exit();
                    // SAFETY: _exit ends the process at once and always may be called. It
                    // skips the exit handlers on purpose: OSMesa's joins llvmpipe's threads
                    // and hangs if another thread is rendering (as SIGKILL would not).
                    unsafe { libc::_exit(128 + signal) };
                }
            }
        })
        .map_err(SignalError::Thread)?;
    Ok(())
}

/// Starts a thread that ends the process at the first stop signal, saying `what` stopped,
/// after removing the temporary files being written (for commands with nothing to save).
pub fn quit_on_signal(what: &'static str) -> Result<(), SignalError> {
    let watched: Vec<i32> = STOP_SIGNALS
        .into_iter()
        .filter(|&s| !inherited_as_ignored(s))
        .collect();
    let mut signals = Signals::new(&watched).map_err(SignalError::Watch)?;
    std::thread::Builder::new()
        .name("stop-signals".into())
        .spawn(move || {
            if let Some(signal) = signals.forever().next() {
                // Held until _exit: nothing writes a new temporary after the cleanup.
                let cleanup = temp_file::remove_all_for_exit();
                let removed = match cleanup.removed() {
                    0 => String::new(),
                    n => format!("; {n} temporary file(s) removed"),
                };
                eprintln!("\n{}: {what} stopped{removed}", name(signal));
                // SAFETY: _exit ends the process at once and always may be called; see
                // `install` for why the exit handlers are skipped.
                unsafe { libc::_exit(128 + signal) };
            }
        })
        .map_err(SignalError::Thread)?;
    Ok(())
}

/// The exit status of a run that a signal stopped: 128 + its number, as shells report it.
pub fn exit_status() -> Option<i32> {
    let signal = RECEIVED.load(Ordering::SeqCst);
    (signal != 0).then_some(128 + signal)
}

/// For an env worker process: a terminal's Ctrl-C reaches the whole process group, but the
/// learner's stop needs the workers to answer the steps in flight. A worker ends when its
/// parent closes its input, whichever way the parent ends.
pub fn ignore_in_env_worker() {
    for signal in STOP_SIGNALS {
        // SAFETY: SIG_IGN installs no handler code, so nothing can run in signal context; the
        // call only changes this process's disposition for a valid signal number.
        unsafe {
            libc::signal(signal, libc::SIG_IGN);
        }
    }
}

fn inherited_as_ignored(signal: i32) -> bool {
    let mut old = std::mem::MaybeUninit::<libc::sigaction>::zeroed();
    // SAFETY: with a null new action, sigaction only writes the current disposition into
    // `old`, a properly aligned, writable sigaction (all-zero is a valid value of it).
    let rc = unsafe { libc::sigaction(signal, std::ptr::null(), old.as_mut_ptr()) };
    // SAFETY: initialised (zeroed, then filled in by sigaction on success).
    let old = unsafe { old.assume_init() };
    rc == 0 && old.sa_sigaction == libc::SIG_IGN
}

fn name(signal: i32) -> &'static str {
    match signal {
        SIGINT => "SIGINT (Ctrl-C)",
        SIGTERM => "SIGTERM",
        SIGHUP => "SIGHUP",
        _ => "signal",
    }
}
