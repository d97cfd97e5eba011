//! Temporary files (and directories) that never outlive their use: every file the trainer
//! writes goes to one beside its destination first, and is renamed into place when whole
//! ([`crate::fsio`], the ONNX export, the evaluation GIF). A [`TempPath`] is removed when it is
//! dropped unless it was renamed into place, so an error anywhere leaves no `*.tmp` behind; and
//! every live one is listed in a process-wide registry that the signal path empties
//! ([`remove_all_for_exit`]) before a signal ends the process, where no destructor runs.
//!
//! Creating, renaming and removing happen while the registry's lock is held, so the signal
//! path sees each temporary either not made yet, or made and listed, or renamed and unlisted.

use std::collections::BTreeMap;
use std::fs::File;
use std::io;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Mutex, MutexGuard};

/// The temporaries alive now, by id.
static LIVE: Mutex<BTreeMap<u64, PathBuf>> = Mutex::new(BTreeMap::new());
/// Ids, unique in this process: two temporaries beside one destination get two names.
static NEXT_ID: AtomicU64 = AtomicU64::new(0);

fn live() -> MutexGuard<'static, BTreeMap<u64, PathBuf>> {
    // A panic while the lock was held leaves the map as consistent as any single insert or
    // remove does: keep using it.
    LIVE.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// A temporary file or directory beside a destination, removed on drop unless persisted.
#[derive(Debug)]
pub struct TempPath {
    id: u64,
    path: PathBuf,
}

/// `dir/.NAME.<pid>-<id>.tmp` for `dest = dir/NAME`: beside the destination (so the rename
/// stays on one file system), hidden, and matched by the repository's `*.tmp` ignore rule.
fn name_beside(dest: &Path, id: u64) -> PathBuf {
    let name = dest
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "file".into());
    dest.with_file_name(format!(".{name}.{}-{id}.tmp", std::process::id()))
}

impl TempPath {
    /// Creates a temporary file beside `dest` (whose directory must exist) and opens it for
    /// writing.
    pub fn create_file_beside(dest: &Path) -> io::Result<(TempPath, File)> {
        let id = NEXT_ID.fetch_add(1, Ordering::Relaxed);
        let path = name_beside(dest, id);
        let mut live = live();
        let file = File::create(&path)?;
        live.insert(id, path.clone());
        Ok((TempPath { id, path }, file))
    }

    /// Creates a temporary directory beside `dest`, for a writer that makes its own files
    /// (dmc's GIF writer has its own temporary name): whatever is in it goes with it.
    pub fn create_dir_beside(dest: &Path) -> io::Result<TempPath> {
        let id = NEXT_ID.fetch_add(1, Ordering::Relaxed);
        let path = name_beside(dest, id);
        let mut live = live();
        std::fs::create_dir(&path)?;
        live.insert(id, path.clone());
        Ok(TempPath { id, path })
    }

    /// The temporary's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Renames the temporary (or, for a directory, `inner` inside it) over `dest`. On an error
    /// the temporary is still removed when the guard drops.
    pub fn persist(self, dest: &Path) -> io::Result<()> {
        let from = self.path.clone();
        self.persist_from(&from, dest)
    }

    /// Renames `self.path()/inner` over `dest`, then removes the directory.
    pub fn persist_inner(self, inner: &Path, dest: &Path) -> io::Result<()> {
        let from = self.path.join(inner);
        self.persist_from(&from, dest)
    }

    fn persist_from(self, from: &Path, dest: &Path) -> io::Result<()> {
        let mut live = live();
        std::fs::rename(from, dest)?;
        if from != self.path {
            let _ = remove(&self.path);
        }
        // Unlisted: the drop has nothing left to remove.
        live.remove(&self.id);
        Ok(())
    }
}

impl Drop for TempPath {
    fn drop(&mut self) {
        let mut live = live();
        if live.remove(&self.id).is_some() {
            let _ = remove(&self.path);
        }
    }
}

fn remove(path: &Path) -> io::Result<()> {
    match std::fs::symlink_metadata(path) {
        Ok(m) if m.is_dir() => std::fs::remove_dir_all(path),
        Ok(_) => std::fs::remove_file(path),
        Err(e) if e.kind() == io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(e),
    }
}

/// The registry, emptied and locked until the process ends: no temporary can be made or
/// renamed after [`remove_all_for_exit`]. Keep it alive until `_exit`.
pub struct ExitCleanup {
    _live: MutexGuard<'static, BTreeMap<u64, PathBuf>>,
    removed: usize,
}

impl ExitCleanup {
    /// How many temporaries were removed.
    pub fn removed(&self) -> usize {
        self.removed
    }
}

/// Removes every live temporary, for a process about to end without running destructors (a
/// signal's `_exit`, or `main` returning with threads still writing).
pub fn remove_all_for_exit() -> ExitCleanup {
    let mut live = live();
    let paths: Vec<PathBuf> = std::mem::take(&mut *live).into_values().collect();
    for path in &paths {
        let _ = remove(path);
    }
    ExitCleanup {
        _live: live,
        removed: paths.len(),
    }
}

/// The paths of the temporaries alive now (for tests and messages).
pub fn live_paths() -> Vec<PathBuf> {
    live().values().cloned().collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    fn entries(dir: &Path) -> Vec<String> {
        let mut names: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        names
    }

    #[test]
    fn a_temporary_goes_unless_persisted() {
        let dir = std::env::temp_dir().join(format!("d3rq-temp-file-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let dest = dir.join("a.bin");

        let (tmp, mut f) = TempPath::create_file_beside(&dest).unwrap();
        f.write_all(b"x").unwrap();
        let name = tmp
            .path()
            .file_name()
            .unwrap()
            .to_string_lossy()
            .into_owned();
        assert!(
            name.starts_with(".a.bin.") && name.ends_with(".tmp"),
            "{name}"
        );
        assert!(live_paths().contains(&tmp.path().to_path_buf()));
        drop(tmp);
        assert!(entries(&dir).is_empty(), "{:?}", entries(&dir));

        let (tmp, mut f) = TempPath::create_file_beside(&dest).unwrap();
        f.write_all(b"y").unwrap();
        let path = tmp.path().to_path_buf();
        tmp.persist(&dest).unwrap();
        assert_eq!(std::fs::read(&dest).unwrap(), b"y");
        assert!(!live_paths().contains(&path));
        assert_eq!(entries(&dir), ["a.bin"]);

        // A directory with a writer's own temporaries in it goes whole.
        let gif = dir.join("eval.gif");
        let tmp = TempPath::create_dir_beside(&gif).unwrap();
        std::fs::write(tmp.path().join("eval.gif.tmp123"), b"half").unwrap();
        drop(tmp);
        assert_eq!(entries(&dir), ["a.bin"]);
        let tmp = TempPath::create_dir_beside(&gif).unwrap();
        std::fs::write(tmp.path().join("eval.gif"), b"gif").unwrap();
        tmp.persist_inner(Path::new("eval.gif"), &gif).unwrap();
        assert_eq!(entries(&dir), ["a.bin", "eval.gif"]);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
