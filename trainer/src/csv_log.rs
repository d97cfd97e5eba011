//! CSV logs (`train.csv`, `eval.csv`): a fixed header, one flushed row per event, and on resume
//! the rows after the checkpoint dropped (they are re-done). Written and read with the `csv`
//! crate; rows are serde structs whose floats keep a fixed number of decimals.

use std::fs::{File, OpenOptions};
use std::path::{Path, PathBuf};

use serde::{Serialize, Serializer};

use crate::fsio::{write_bytes_atomically, WriteError};

/// Columns of both logs, in [`Row`]'s field order.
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
    "update_ms",
];

/// Column counts of logs written by earlier versions (before `actor`, before `update_ms`):
/// every column added since is appended, so on resume their rows get empty cells at the end.
const OLDER_COLUMN_COUNTS: &[usize] = &[13, 14];

/// One row; `None` (and a non-finite loss) is written as an empty cell.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Row {
    /// Frames so far (agent steps × action repeat).
    pub frame: u64,
    /// Agent steps so far.
    pub step: u64,
    /// Episodes finished so far.
    pub episode: u64,
    /// Episode return (mean over evaluation episodes for eval.csv).
    #[serde(serialize_with = "decimals_4")]
    pub episode_return: f64,
    /// Agent steps of the episode (mean for eval.csv).
    #[serde(serialize_with = "decimals_1")]
    pub episode_length: f64,
    /// Standard deviation of returns (eval.csv).
    #[serde(serialize_with = "optional_6")]
    pub return_std: Option<f64>,
    /// Frames per second over the episode (training) or since the previous evaluation.
    #[serde(serialize_with = "decimals_2")]
    pub fps: f64,
    /// Mean critic loss over the episode's updates.
    #[serde(serialize_with = "optional_6")]
    pub critic_loss: Option<f64>,
    /// Mean actor loss.
    #[serde(serialize_with = "optional_6")]
    pub actor_loss: Option<f64>,
    /// Mean Q(x_t, a_t).
    #[serde(serialize_with = "optional_6")]
    pub mean_q: Option<f64>,
    /// Exploration σ at the row's step.
    #[serde(serialize_with = "decimals_4")]
    pub stddev: f64,
    /// Learner updates so far.
    pub updates: u64,
    /// Training wall time so far, seconds.
    #[serde(serialize_with = "decimals_1")]
    pub wall_s: f64,
    /// Who collected the episode: `local-K` (an actor of the learner's machine), `remote-K`
    /// (an actor through the broker); `learner` for evaluations.
    pub actor: String,
    /// Mean wall milliseconds of the learner's updates since the previous row (the update's
    /// work alone: no waiting for a batch, no acting), so a row shows what the learner alone
    /// would allow: `1000 / update_ms` updates per second.
    #[serde(serialize_with = "optional_2")]
    pub update_ms: Option<f64>,
}

fn decimals<S: Serializer>(x: f64, places: usize, s: S) -> Result<S::Ok, S::Error> {
    s.collect_str(&format_args!("{x:.places$}"))
}

fn decimals_1<S: Serializer>(x: &f64, s: S) -> Result<S::Ok, S::Error> {
    decimals(*x, 1, s)
}

fn decimals_2<S: Serializer>(x: &f64, s: S) -> Result<S::Ok, S::Error> {
    decimals(*x, 2, s)
}

fn decimals_4<S: Serializer>(x: &f64, s: S) -> Result<S::Ok, S::Error> {
    decimals(*x, 4, s)
}

fn optional_2<S: Serializer>(x: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
    match x {
        Some(v) if v.is_finite() => decimals(*v, 2, s),
        _ => s.serialize_str(""),
    }
}

fn optional_6<S: Serializer>(x: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
    match x {
        Some(v) if v.is_finite() => decimals(*v, 6, s),
        _ => s.serialize_str(""),
    }
}

/// An append-only CSV log.
#[derive(Debug)]
pub struct CsvLog {
    path: PathBuf,
    writer: csv::Writer<File>,
}

fn csv_error(path: &Path, e: csv::Error) -> WriteError {
    WriteError {
        path: path.to_path_buf(),
        source: std::io::Error::other(e),
    }
}

impl CsvLog {
    /// Opens `path` for appending, writing the header if the file is new or empty.
    pub fn open(path: &Path) -> Result<Self, WriteError> {
        let err = |source| WriteError {
            path: path.to_path_buf(),
            source,
        };
        let file = OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .map_err(err)?;
        let empty = file.metadata().map_err(err)?.len() == 0;
        let mut writer = csv::WriterBuilder::new()
            .has_headers(false)
            .from_writer(file);
        if empty {
            writer
                .write_record(COLUMNS)
                .and_then(|()| writer.flush().map_err(csv::Error::from))
                .map_err(|e| csv_error(path, e))?;
        }
        Ok(Self {
            path: path.to_path_buf(),
            writer,
        })
    }

    /// Appends a row (flushed, so a kill loses at most the row being written).
    pub fn write(&mut self, row: &Row) -> Result<(), WriteError> {
        self.writer
            .serialize(row)
            .and_then(|()| self.writer.flush().map_err(csv::Error::from))
            .map_err(|e| csv_error(&self.path, e))
    }

    /// Rewrites `path` (atomically) keeping the header and the rows with `frame <= last_frame`
    /// (no row when `last_frame` is `None`). A log from before the `actor` or `update_ms`
    /// column gets them (empty in the old rows).
    pub fn truncate_after(path: &Path, last_frame: Option<u64>) -> Result<(), WriteError> {
        let Ok(file) = File::open(path) else {
            return Ok(()); // nothing logged yet
        };
        let mut reader = csv::ReaderBuilder::new()
            .has_headers(false)
            .flexible(true)
            .from_reader(file);
        let mut out = csv::Writer::from_writer(Vec::new());
        out.write_record(COLUMNS).map_err(|e| csv_error(path, e))?;
        let mut columns = COLUMNS.len();
        for (i, record) in reader.records().enumerate() {
            let mut record = record.map_err(|e| csv_error(path, e))?;
            if i == 0 {
                columns = record.len();
                continue;
            }
            let frame = record.get(0).and_then(|f| f.parse::<u64>().ok());
            // Complete rows up to the checkpoint; a torn last line is dropped.
            let complete = record.len() == columns;
            let keep = matches!((frame, last_frame), (Some(f), Some(last)) if f <= last);
            if complete && keep {
                if OLDER_COLUMN_COUNTS.contains(&columns) {
                    for _ in columns..COLUMNS.len() {
                        record.push_field("");
                    }
                }
                out.write_record(&record).map_err(|e| csv_error(path, e))?;
            }
        }
        let bytes = out
            .into_inner()
            .map_err(|e| csv_error(path, e.into_error().into()))?;
        write_bytes_atomically(path, &bytes)
    }

    /// Reads `(frame, episode_return)` of every row (for the curve).
    pub fn read_returns(path: &Path) -> Vec<(u64, f64)> {
        let Ok(file) = File::open(path) else {
            return Vec::new();
        };
        csv::ReaderBuilder::new()
            .flexible(true)
            .from_reader(file)
            .records()
            .map_while(Result::ok)
            .filter_map(|r| Some((r.get(0)?.parse().ok()?, r.get(3)?.parse().ok()?)))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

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
    fn logs_from_before_the_actor_and_update_columns_get_them_on_resume() {
        let dir = std::env::temp_dir().join(format!("d3rq-csv-old-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("train.csv");
        let old_header = COLUMNS[..13].join(",");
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
        assert!(lines[1].ends_with("5.0,,"), "{}", lines[1]);
        assert!(lines[2].ends_with(",remote-2,"), "{}", lines[2]);
        assert!(lines.iter().all(|l| l.split(',').count() == COLUMNS.len()));

        // A log with `actor` but not `update_ms` (the version before it).
        let header_14 = COLUMNS[..14].join(",");
        std::fs::write(
            &path,
            format!("{header_14}\n1000,500,1,10.0,500.0,,2.00,,,,1.0000,0,5.0,local-0\n"),
        )
        .unwrap();
        CsvLog::truncate_after(&path, Some(1000)).unwrap();
        let mut log = CsvLog::open(&path).unwrap();
        log.write(&Row {
            frame: 2000,
            actor: "local-0".into(),
            update_ms: Some(612.345),
            ..Default::default()
        })
        .unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], COLUMNS.join(","));
        assert!(lines[1].ends_with("5.0,local-0,"), "{}", lines[1]);
        assert!(lines[2].ends_with(",local-0,612.35"), "{}", lines[2]);
        assert!(lines.iter().all(|l| l.split(',').count() == COLUMNS.len()));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
