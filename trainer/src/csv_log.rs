//! CSV logs (`train.csv`, `eval.csv`): a fixed header, one flushed row per event, and on resume
//! the rows after the checkpoint dropped (they are re-done).

use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};

use crate::fsio::{write_bytes_atomically, WriteError};

/// Columns of both logs.
pub const COLUMNS: &[&str] = &[
    "frame",
    "step",
    "episode",
    "episode_return",
    "episode_length",
    "return_std",
    "fps",
    "critic_loss",
    "actor_loss",
    "mean_q",
    "stddev",
    "updates",
    "wall_s",
    "actor",
];

/// The columns of logs written before the `actor` column existed (migrated on resume).
const COLUMNS_BEFORE_ACTOR: usize = 13;

/// One row; `None` is written as an empty cell.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Row {
    /// Frames so far (agent steps × action repeat).
    pub frame: u64,
    /// Agent steps so far.
    pub step: u64,
    /// Episodes finished so far.
    pub episode: u64,
    /// Episode return (mean over evaluation episodes for eval.csv).
    pub episode_return: f64,
    /// Agent steps of the episode (mean for eval.csv).
    pub episode_length: f64,
    /// Standard deviation of returns (eval.csv).
    pub return_std: Option<f64>,
    /// Frames per second over the episode (training) or since the previous evaluation.
    pub fps: f64,
    /// Mean critic loss over the episode's updates.
    pub critic_loss: Option<f64>,
    /// Mean actor loss.
    pub actor_loss: Option<f64>,
    /// Mean Q(x_t, a_t).
    pub mean_q: Option<f64>,
    /// Exploration σ at the row's step.
    pub stddev: f64,
    /// Learner updates so far.
    pub updates: u64,
    /// Training wall time so far, seconds.
    pub wall_s: f64,
    /// Who collected the episode: `local-K` (an actor of the learner's machine), `remote-K`
    /// (an actor through the broker); `learner` for evaluations.
    pub actor: String,
}

fn cell(v: Option<f64>) -> String {
    match v {
        Some(x) if x.is_finite() => format!("{x:.6}"),
        _ => String::new(),
    }
}

impl Row {
    fn to_line(&self) -> String {
        format!(
            "{},{},{},{:.4},{:.1},{},{:.2},{},{},{},{:.4},{},{:.1},{}\n",
            self.frame,
            self.step,
            self.episode,
            self.episode_return,
            self.episode_length,
            cell(self.return_std),
            self.fps,
            cell(self.critic_loss),
            cell(self.actor_loss),
            cell(self.mean_q),
            self.stddev,
            self.updates,
            self.wall_s,
            self.actor
        )
    }
}

/// An append-only CSV log.
#[derive(Debug)]
pub struct CsvLog {
    path: PathBuf,
    file: File,
}

impl CsvLog {
    /// Opens `path` for appending, writing the header if the file is new or empty.
    pub fn open(path: &Path) -> Result<Self, WriteError> {
        let err = |source| WriteError {
            path: path.to_path_buf(),
            source,
        };
        let mut file = OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .map_err(err)?;
        if file.metadata().map_err(err)?.len() == 0 {
            file.write_all(format!("{}\n", COLUMNS.join(",")).as_bytes())
                .map_err(err)?;
        }
        Ok(Self {
            path: path.to_path_buf(),
            file,
        })
    }

    /// Appends a row.
    pub fn write(&mut self, row: &Row) -> Result<(), WriteError> {
        self.file
            .write_all(row.to_line().as_bytes())
            .and_then(|()| self.file.flush())
            .map_err(|source| WriteError {
                path: self.path.clone(),
                source,
            })
    }

    /// Rewrites `path` (atomically) keeping the header and the rows with `frame <= last_frame`
    /// (no row when `last_frame` is `None`). A log from before the `actor` column gets it
    /// (empty in the old rows).
    pub fn truncate_after(path: &Path, last_frame: Option<u64>) -> Result<(), WriteError> {
        let Ok(file) = File::open(path) else {
            return Ok(()); // nothing logged yet
        };
        let mut kept = String::new();
        let mut columns = COLUMNS.len();
        for (i, line) in BufReader::new(file).lines().enumerate() {
            let line = line.map_err(|source| WriteError {
                path: path.to_path_buf(),
                source,
            })?;
            if i == 0 {
                columns = line.split(',').count();
                kept.push_str(&COLUMNS.join(","));
                kept.push('\n');
                continue;
            }
            let frame = line.split(',').next().and_then(|f| f.parse::<u64>().ok());
            // Complete rows up to the checkpoint; a torn last line is dropped.
            let complete = line.split(',').count() == columns;
            let keep = matches!((frame, last_frame), (Some(f), Some(last)) if f <= last);
            if complete && keep {
                kept.push_str(&line);
                if columns == COLUMNS_BEFORE_ACTOR {
                    kept.push(',');
                }
                kept.push('\n');
            }
        }
        write_bytes_atomically(path, kept.as_bytes())
    }

    /// Reads `(frame, episode_return)` of every row (for the curve).
    pub fn read_returns(path: &Path) -> Vec<(u64, f64)> {
        let Ok(file) = File::open(path) else {
            return Vec::new();
        };
        BufReader::new(file)
            .lines()
            .skip(1)
            .map_while(Result::ok)
            .filter_map(|line| {
                let mut cells = line.split(',');
                let frame = cells.next()?.parse().ok()?;
                let ret = cells.nth(2)?.parse().ok()?;
                Some((frame, ret))
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_append_and_truncate_after_a_frame() {
        let dir = std::env::temp_dir().join(format!("d3rq-csv-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("train.csv");
        let mut log = CsvLog::open(&path).unwrap();
        for k in 1..=4u64 {
            log.write(&Row {
                frame: 1000 * k,
                episode_return: k as f64,
                ..Default::default()
            })
            .unwrap();
        }
        drop(log);
        // A torn row, as a kill mid-write could leave.
        std::fs::OpenOptions::new()
            .append(true)
            .open(&path)
            .unwrap()
            .write_all(b"5000,2500,5")
            .unwrap();
        CsvLog::truncate_after(&path, Some(2000)).unwrap();
        assert_eq!(CsvLog::read_returns(&path), vec![(1000, 1.0), (2000, 2.0)]);
        let mut log = CsvLog::open(&path).unwrap();
        log.write(&Row {
            frame: 3000,
            episode_return: 9.0,
            ..Default::default()
        })
        .unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert_eq!(text.lines().count(), 4);
        assert!(text.starts_with("frame,step,episode,episode_return"));
        assert_eq!(CsvLog::read_returns(&path).last(), Some(&(3000, 9.0)));
        CsvLog::truncate_after(&path, None).unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap().lines().count(), 1);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_log_from_before_the_actor_column_gets_it_on_resume() {
        let dir = std::env::temp_dir().join(format!("d3rq-csv-old-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("train.csv");
        let old_header = COLUMNS[..COLUMNS_BEFORE_ACTOR].join(",");
        std::fs::write(
            &path,
            format!("{old_header}\n1000,500,1,10.0,500.0,,2.00,,,,1.0000,0,5.0\n2000,1000,2,11.0,500.0,,2.00,,,,1.0000,0,9.0\n"),
        )
        .unwrap();
        CsvLog::truncate_after(&path, Some(1000)).unwrap();
        let mut log = CsvLog::open(&path).unwrap();
        log.write(&Row {
            frame: 2000,
            actor: "remote-2".into(),
            ..Default::default()
        })
        .unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], COLUMNS.join(","));
        assert!(lines[1].ends_with("5.0,"), "{}", lines[1]);
        assert!(lines[2].ends_with(",remote-2"), "{}", lines[2]);
        assert!(lines.iter().all(|l| l.split(',').count() == COLUMNS.len()));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
