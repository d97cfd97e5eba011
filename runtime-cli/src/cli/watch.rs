//! `runtime run --watch`: follows the model file. When it is replaced (another inode, size or
//! modification time: `mv new.onnx model.onnx` swaps it atomically), a thread beside the loop
//! loads it with the run's model options and offers it as the next version; the loop takes
//! it at its next tick ([`runtime::PolicyUpdater`]). A file that cannot be loaded (a
//! half-written copy, say) or is refused is reported on stderr and the loop keeps its
//! version; the next change is tried again.

use std::os::unix::fs::MetadataExt;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, SystemTime};

use runtime::PolicyUpdater;

use super::ModelArgs;

/// How often the file is looked at.
pub const WATCH_EVERY: Duration = Duration::from_millis(100);

/// What tells one version of the file from the next.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Stamp {
    inode: u64,
    len: u64,
    modified: Option<SystemTime>,
}

fn stamp(path: &std::path::Path) -> Option<Stamp> {
    let m = std::fs::metadata(path).ok()?;
    Some(Stamp {
        inode: m.ino(),
        len: m.len(),
        modified: m.modified().ok(),
    })
}

/// The thread that watches the file; stopped and joined on drop.
pub struct FileWatch {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl FileWatch {
    /// Watches `model.model`, offering each replacement to `updater` as the version after
    /// the one running (the file as first loaded is version 0).
    pub fn start(model: ModelArgs, updater: PolicyUpdater) -> std::io::Result<FileWatch> {
        let stop = Arc::new(AtomicBool::new(false));
        let stopped = Arc::clone(&stop);
        let thread = std::thread::Builder::new()
            .name("model-watch".into())
            .spawn(move || {
                let path = model.model.clone();
                let mut seen = stamp(&path);
                let mut next = updater.running_version() + 1;
                while !stopped.load(Ordering::Relaxed) {
                    std::thread::sleep(WATCH_EVERY);
                    updater.collect();
                    let now = stamp(&path);
                    if now.is_none() || now == seen {
                        continue;
                    }
                    seen = now;
                    let started = std::time::Instant::now();
                    let offered = model.load().and_then(|p| Ok(updater.offer(p, next)?));
                    match offered {
                        Ok(()) => {
                            let at = SystemTime::now()
                                .duration_since(SystemTime::UNIX_EPOCH)
                                .map_or(0.0, |d| d.as_secs_f64());
                            eprintln!(
                                "{}: replaced; offered as version {next} at {at:.6} (loaded and checked in {:.1} ms)",
                                path.display(),
                                started.elapsed().as_secs_f64() * 1e3
                            );
                            next += 1;
                        }
                        Err(e) => eprintln!(
                            "{}: replaced, but not taken: {e:#} (waiting for the next change)",
                            path.display()
                        ),
                    }
                }
            })?;
        Ok(FileWatch {
            stop,
            thread: Some(thread),
        })
    }
}

impl Drop for FileWatch {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
