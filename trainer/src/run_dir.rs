//! The run directory `runs/<task>/<UTC timestamp>_s<seed>/`: resolved config, versions, logs,
//! curve, GIF and checkpoint.

use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

use serde::Serialize;

use crate::config::Config;
use crate::fsio::{write_bytes_atomically, WriteError};

/// Resolved configuration.
pub const CONFIG_FILE: &str = "config.toml";
/// Versions, command line, device.
pub const RUN_INFO_FILE: &str = "run.toml";
/// One row per training episode.
pub const TRAIN_CSV: &str = "train.csv";
/// One row per evaluation.
pub const EVAL_CSV: &str = "eval.csv";
/// Learning curve.
pub const CURVE_PNG: &str = "curve.png";
/// First episode of the latest evaluation.
pub const EVAL_GIF: &str = "eval.gif";

/// `YYYYmmdd_HHMMSS` in UTC for a Unix time.
pub fn utc_stamp(unix_seconds: u64) -> String {
    let days = (unix_seconds / 86_400) as i64;
    let rem = unix_seconds % 86_400;
    // Howard Hinnant's days-to-civil algorithm.
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}{month:02}{day:02}_{:02}{:02}{:02}",
        rem / 3600,
        (rem / 60) % 60,
        rem % 60
    )
}

fn now_unix() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0)
}

/// Versions stamped into every run.
#[derive(Debug, Clone, Serialize)]
pub struct Versions {
    /// This crate's version.
    pub trainer: String,
    /// The git commit of the source tree, when git can tell.
    pub git_commit: String,
    /// MuJoCo library version.
    pub mujoco: String,
    /// libtorch version (from the install the trainer was built against).
    pub libtorch: String,
    /// tch crate version.
    pub tch: String,
}

impl Versions {
    /// The versions of this build and process.
    pub fn current() -> Self {
        let git_commit = std::process::Command::new("git")
            .args([
                "-C",
                env!("CARGO_MANIFEST_DIR"),
                "rev-parse",
                "--short=12",
                "HEAD",
            ])
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
            .unwrap_or_else(|| "unknown".into());
        Self {
            trainer: env!("CARGO_PKG_VERSION").to_string(),
            git_commit,
            mujoco: mujoco::mujoco_version(),
            libtorch: env!("D3RQ_LIBTORCH_VERSION").to_string(),
            tch: "0.24.0".to_string(),
        }
    }
}

#[derive(Serialize)]
struct RunInfo<'a> {
    started_utc: String,
    command: String,
    device: String,
    resumes: u32,
    versions: &'a Versions,
}

/// Creates `runs_dir/<task>/<stamp>_s<seed>` (with `-2`, `-3`, ... if taken) and writes the
/// config into it.
pub fn create(config: &Config) -> Result<PathBuf, WriteError> {
    let base = config.runs_dir.join(&config.task);
    let stem = format!("{}_s{}", utc_stamp(now_unix()), config.seed);
    let err = |path: &Path, source| WriteError {
        path: path.to_path_buf(),
        source,
    };
    std::fs::create_dir_all(&base).map_err(|e| err(&base, e))?;
    let mut dir = base.join(&stem);
    let mut n = 2;
    // create_dir, not a look then a create: two runs started in one second with one seed get
    // two directories.
    loop {
        match std::fs::create_dir(&dir) {
            Ok(()) => break,
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                dir = base.join(format!("{stem}-{n}"));
                n += 1;
            }
            Err(e) => return Err(err(&dir, e)),
        }
    }
    write_config(&dir, config)?;
    Ok(dir)
}

/// Writes the resolved config.
pub fn write_config(dir: &Path, config: &Config) -> Result<(), WriteError> {
    let text = format!(
        "# Resolved configuration of this run (trainer {}); `trainer train --resume` reads it.\n{}",
        env!("CARGO_PKG_VERSION"),
        config.to_toml()
    );
    write_bytes_atomically(&dir.join(CONFIG_FILE), text.as_bytes())
}

/// Writes `run.toml`: versions, the command line, the device, the resume count.
pub fn write_run_info(
    dir: &Path,
    device: &str,
    resumes: u32,
    versions: &Versions,
) -> Result<(), WriteError> {
    let info = RunInfo {
        started_utc: utc_stamp(now_unix()),
        command: std::env::args().collect::<Vec<_>>().join(" "),
        device: device.to_string(),
        resumes,
        versions,
    };
    let text = toml::to_string(&info).unwrap_or_default();
    write_bytes_atomically(&dir.join(RUN_INFO_FILE), text.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utc_stamps() {
        assert_eq!(utc_stamp(0), "19700101_000000");
        assert_eq!(utc_stamp(951_782_400), "20000229_000000");
        assert_eq!(utc_stamp(1_765_743_045), "20251214_201045");
    }
}
