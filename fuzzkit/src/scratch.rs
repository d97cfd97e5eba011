//! Scratch directories for tests: one fresh directory per call, removed when the test passes,
//! kept (and named on stderr) when it fails, for a look at what the run left.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

/// A test's scratch directory (see the module docs); it derefs to its path.
pub struct Scratch(PathBuf);

impl std::ops::Deref for Scratch {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl AsRef<Path> for Scratch {
    fn as_ref(&self) -> &Path {
        &self.0
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        if std::thread::panicking() {
            eprintln!("kept for inspection: {}", self.0.display());
        } else {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

/// A fresh directory `d3rq-{suite}-{test}-{pid}-{call}` under the temp dir, its own for each
/// call: tests of one binary run in parallel threads of one process, so the process id alone
/// would let one test remove another's files.
///
/// # Panics
/// When the directory cannot be made (a test's setup failing is its failure).
pub fn scratch(suite: &str, test: &str) -> Scratch {
    static CALLS: AtomicUsize = AtomicUsize::new(0);
    let call = CALLS.fetch_add(1, Ordering::Relaxed);
    let pid = std::process::id();
    let dir = std::env::temp_dir().join(format!("d3rq-{suite}-{test}-{pid}-{call}"));
    let _ = std::fs::remove_dir_all(&dir);
    if let Err(e) = std::fs::create_dir_all(&dir) {
        panic!("cannot make the scratch directory {}: {e}", dir.display());
    }
    Scratch(dir)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_call_gets_its_own_directory_removed_after() {
        let (a, b) = (scratch("fuzzkit", "t"), scratch("fuzzkit", "t"));
        assert_ne!(&*a, &*b);
        assert!(a.is_dir() && b.is_dir());
        let kept = a.to_path_buf();
        drop(a);
        assert!(!kept.exists());
    }
}
