//! Atomic file writes: everything the trainer writes (checkpoints, configs, CSV rewrites, plots)
//! goes to a temporary file beside the target, is synced, then renamed over it, so a kill at any
//! instant leaves either the old file or the new one, never half of one.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::temp_file::TempPath;

/// A write that failed, naming the file.
#[derive(Debug, thiserror::Error)]
#[error("writing {path}: {source}")]
pub struct WriteError {
    /// The file being written.
    pub path: PathBuf,
    /// The I/O error.
    #[source]
    pub source: std::io::Error,
}

/// Creates the directories above `path`; where one of them is a file (`/etc/passwd/x`), says so
/// rather than "File exists".
pub fn create_parent_dirs(path: &Path) -> Result<(), WriteError> {
    let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) else {
        return Ok(());
    };
    std::fs::create_dir_all(dir).map_err(|source| WriteError {
        path: path.to_path_buf(),
        source: match file_in_the_way(path) {
            Some(file) => not_a_directory(&file),
            None => source,
        },
    })
}

/// The nearest existing ancestor of `path`'s directory when it is not a directory (so `path`
/// cannot be written): `/etc/passwd` for `/etc/passwd/x.onnx`.
pub fn file_in_the_way(path: &Path) -> Option<PathBuf> {
    path.parent()?
        .ancestors()
        .filter(|a| !a.as_os_str().is_empty())
        .find(|a| a.exists())
        .filter(|a| !a.is_dir())
        .map(Path::to_path_buf)
}

/// The error for [`file_in_the_way`].
pub fn not_a_directory(file: &Path) -> std::io::Error {
    std::io::Error::other(format!(
        "{} is not a directory (a file is there), so nothing can be written under it; give a \
         path in a directory",
        file.display()
    ))
}

/// Makes a rename into `path`'s directory durable.
pub fn sync_parent_dir(path: &Path) {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        if let Ok(d) = File::open(dir) {
            let _ = d.sync_all();
        }
    }
}

/// Writes `path` atomically with `fill` writing the content: into a [`TempPath`] beside it,
/// synced, then renamed over it (an error or a signal leaves no temporary).
pub fn write_atomically(
    path: &Path,
    fill: impl FnOnce(&mut BufWriter<File>) -> std::io::Result<()>,
) -> Result<(), WriteError> {
    create_parent_dirs(path)?;
    let result = (|| {
        let (tmp, file) = TempPath::create_file_beside(path)?;
        let mut w = BufWriter::with_capacity(1 << 20, file);
        fill(&mut w)?;
        w.flush()?;
        let file = w.into_inner().map_err(|e| e.into_error())?;
        file.sync_all()?;
        drop(file);
        tmp.persist(path)?;
        sync_parent_dir(path);
        Ok(())
    })();
    result.map_err(|source| WriteError {
        path: path.to_path_buf(),
        source,
    })
}

/// Writes `bytes` to `path` atomically.
pub fn write_bytes_atomically(path: &Path, bytes: &[u8]) -> Result<(), WriteError> {
    write_atomically(path, |w| w.write_all(bytes))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replaces_the_file_and_leaves_no_temporary() {
        let dir = std::env::temp_dir().join(format!("d3rq-fsio-{}", std::process::id()));
        let path = dir.join("a.txt");
        write_bytes_atomically(&path, b"one").unwrap();
        write_bytes_atomically(&path, b"two").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"two");
        let failed = write_atomically(&path, |_| Err(std::io::Error::other("boom")));
        assert!(failed.unwrap_err().to_string().contains("a.txt"));
        assert_eq!(
            std::fs::read(&path).unwrap(),
            b"two",
            "a failed write keeps the old file"
        );
        let names: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names.len(), 1, "{names:?}");
        let e = write_bytes_atomically(&path.join("under-a-file.txt"), b"x")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains(&format!("{} is not a directory", path.display())),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
