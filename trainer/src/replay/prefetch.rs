//! A sampler thread that keeps a few batches ready, so the learner never waits on sampling,
//! stack rebuilding, augmentation or tensor creation; or, with a depth of 0, sampling on the
//! learner's own thread when it asks. The thread samples ahead, from the replay as it is then:
//! whether a batch was drawn before or after an episode went in depends on timing, so only the
//! inline sampler makes a run reproducible bit for bit (`trainer train --deterministic`).

use std::cell::RefCell;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError, SyncSender};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use super::{SampleError, SharedReplay};
use crate::rng::Rng;

/// A prepared batch and the sampler's RNG state right after drawing it (what a checkpoint
/// stores, so that a resumed sampler continues the same random stream).
#[derive(Debug)]
pub struct Prepared<T> {
    /// The converted batch.
    pub item: T,
    /// RNG state after this batch.
    pub rng_after: Rng,
}

/// Why the prefetcher could not deliver.
#[derive(Debug, thiserror::Error)]
pub enum PrefetchError {
    /// The sampler thread ended (it panicked or its conversion failed earlier).
    #[error("the replay sampler thread stopped unexpectedly")]
    WorkerGone,
    /// Another thread panicked while holding the replay lock.
    #[error("the replay lock is poisoned (a thread panicked while writing the replay)")]
    Poisoned,
    /// Turning a host batch into its final form failed.
    #[error("preparing a batch failed: {0}")]
    Convert(String),
    /// No batch arrived in time (the replay stayed empty).
    #[error("no batch within {0:?}: {1}")]
    Timeout(Duration, String),
}

type Message<T> = Result<Prepared<T>, PrefetchError>;

/// Owns the sampler thread (dropping it stops the thread), or the inline sampler.
pub struct Prefetcher<T: Send + 'static> {
    rx: Option<Receiver<Message<T>>>,
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<()>>,
    inline: Option<RefCell<Inline<T>>>,
}

/// What the inline sampler draws with (depth 0).
struct Inline<T> {
    replay: SharedReplay,
    batch_size: usize,
    augment: bool,
    rng: Rng,
    convert: Box<dyn FnMut(super::HostBatch) -> Result<T, String> + Send>,
}

impl<T> Inline<T> {
    fn draw(&mut self) -> Message<T> {
        let drawn = self
            .replay
            .read()?
            .sample(self.batch_size, self.augment, &mut self.rng);
        let batch = drawn.map_err(|e| PrefetchError::Timeout(Duration::ZERO, e.to_string()))?;
        let item = (self.convert)(batch).map_err(PrefetchError::Convert)?;
        Ok(Prepared {
            item,
            rng_after: self.rng.clone(),
        })
    }
}

impl<T: Send + 'static> Prefetcher<T> {
    /// Starts a thread drawing batches of `batch_size` from `replay` with `rng`, converting each
    /// with `convert` and keeping up to `depth` ready; with `depth` 0, no thread: each
    /// [`Prefetcher::next`] draws and converts on the caller's thread.
    pub fn spawn<F, E>(
        replay: SharedReplay,
        batch_size: usize,
        augment: bool,
        mut rng: Rng,
        depth: usize,
        mut convert: F,
    ) -> Self
    where
        F: FnMut(super::HostBatch) -> Result<T, E> + Send + 'static,
        E: std::fmt::Display,
    {
        if depth == 0 {
            return Self {
                rx: None,
                stop: Arc::new(AtomicBool::new(false)),
                handle: None,
                inline: Some(RefCell::new(Inline {
                    replay,
                    batch_size,
                    augment,
                    rng,
                    convert: Box::new(move |host| convert(host).map_err(|e| e.to_string())),
                })),
            };
        }
        let (tx, rx): (SyncSender<Message<T>>, _) = mpsc::sync_channel(depth.max(1));
        let stop = Arc::new(AtomicBool::new(false));
        let stop_worker = Arc::clone(&stop);
        let handle = std::thread::Builder::new()
            .name("replay-sampler".into())
            .spawn(move || {
                while !stop_worker.load(Ordering::Relaxed) {
                    let drawn = match replay.read() {
                        Ok(r) => r.sample(batch_size, augment, &mut rng),
                        Err(e) => {
                            let _ = tx.send(Err(e));
                            return;
                        }
                    };
                    let batch = match drawn {
                        Ok(b) => b,
                        Err(SampleError::Empty { .. }) => {
                            // Actors have not committed a complete episode yet.
                            std::thread::sleep(Duration::from_millis(5));
                            continue;
                        }
                    };
                    let message = convert(batch)
                        .map(|item| Prepared {
                            item,
                            rng_after: rng.clone(),
                        })
                        .map_err(|e| PrefetchError::Convert(e.to_string()));
                    let failed = message.is_err();
                    if tx.send(message).is_err() || failed {
                        return; // receiver dropped, or the error was delivered
                    }
                }
            })
            .ok();
        Self {
            rx: Some(rx),
            stop,
            handle,
            inline: None,
        }
    }

    /// The next batch, waiting at most `timeout` for one.
    pub fn next_timeout(&self, timeout: Duration) -> Result<Prepared<T>, PrefetchError> {
        if let Some(inline) = &self.inline {
            return inline.borrow_mut().draw();
        }
        let rx = self.rx.as_ref().ok_or(PrefetchError::WorkerGone)?;
        if self.handle.is_none() {
            return Err(PrefetchError::WorkerGone);
        }
        match rx.recv_timeout(timeout) {
            Ok(message) => message,
            Err(RecvTimeoutError::Timeout) => Err(PrefetchError::Timeout(
                timeout,
                "the replay holds no complete n-step transition".into(),
            )),
            Err(RecvTimeoutError::Disconnected) => Err(PrefetchError::WorkerGone),
        }
    }

    /// The next batch (waits up to ten minutes, which only an empty replay can exhaust).
    pub fn next(&self) -> Result<Prepared<T>, PrefetchError> {
        self.next_timeout(Duration::from_secs(600))
    }
}

impl<T: Send + 'static> Drop for Prefetcher<T> {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        // Dropping the receiver unblocks a sender waiting on a full queue.
        drop(self.rx.take());
        if let Some(handle) = self.handle.take() {
            let _ = handle.join();
        }
    }
}
