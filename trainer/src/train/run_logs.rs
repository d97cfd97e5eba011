//! What a run writes a person can read while it runs: `train.csv` and `eval.csv` (a row per
//! training episode and per evaluation), the learning curve PNG redrawn after each evaluation,
//! and the evaluation GIF, encoded on a background thread.

use std::path::{Path, PathBuf};
use std::thread::JoinHandle;

use dmc::video::GifRecorder;

use crate::agent::UpdateValues;
use crate::csv_log::{CsvLog, Row};
use crate::fsio::WriteError;
use crate::plot::{write_curve, Curve, PlotError};
use crate::run_dir::{CURVE_PNG, EVAL_CSV, EVAL_GIF, TRAIN_CSV};
use crate::temp_file::TempPath;

/// Running means of update statistics between two training rows.
#[derive(Debug, Default, Clone)]
pub struct MetricsAcc {
    sum: UpdateValues,
    seconds: f64,
    count: u64,
}

/// The means over the updates of one training row (all `None` without updates).
#[derive(Debug, Default, Clone, Copy, PartialEq)]
pub struct UpdateMeans {
    /// Mean critic loss.
    pub critic_loss: Option<f64>,
    /// Mean actor loss.
    pub actor_loss: Option<f64>,
    /// Mean Q(x_t, a_t).
    pub mean_q: Option<f64>,
    /// Mean wall milliseconds per update.
    pub update_ms: Option<f64>,
}

impl MetricsAcc {
    /// Adds one update's values and the wall seconds it took.
    pub fn add(&mut self, v: UpdateValues, seconds: f64) {
        self.sum.critic_loss += v.critic_loss;
        self.sum.actor_loss += v.actor_loss;
        self.sum.q_mean += v.q_mean;
        self.seconds += seconds;
        self.count += 1;
    }

    /// The means, then resets.
    pub fn take(&mut self) -> UpdateMeans {
        let out = if self.count == 0 {
            UpdateMeans::default()
        } else {
            let n = self.count as f64;
            UpdateMeans {
                critic_loss: Some(self.sum.critic_loss / n),
                actor_loss: Some(self.sum.actor_loss / n),
                mean_q: Some(self.sum.q_mean / n),
                update_ms: Some(1000.0 * self.seconds / n),
            }
        };
        *self = Self::default();
        out
    }
}

/// A run directory's logs, curve and GIF.
pub struct RunLogs {
    dir: PathBuf,
    train_log: CsvLog,
    eval_log: CsvLog,
    train_points: Vec<(u64, f64)>,
    eval_points: Vec<(u64, f64)>,
    gif_writer: Option<JoinHandle<()>>,
}

impl RunLogs {
    /// Drops the rows a resumed run will write again: training rows after the checkpoint's
    /// `frame`, evaluations after its last evaluation (an evaluation logged after the
    /// checkpoint but at its frame is re-done too, hence its own bound).
    pub fn truncate_for_resume(
        dir: &Path,
        frame: u64,
        last_eval_frame: Option<u64>,
    ) -> Result<(), WriteError> {
        CsvLog::truncate_after(&dir.join(TRAIN_CSV), Some(frame))?;
        CsvLog::truncate_after(&dir.join(EVAL_CSV), last_eval_frame)
    }

    /// Opens the logs in `dir` for appending, with the returns already in them for the curve.
    pub fn open(dir: &Path) -> Result<Self, WriteError> {
        Ok(RunLogs {
            dir: dir.to_path_buf(),
            train_log: CsvLog::open(&dir.join(TRAIN_CSV))?,
            eval_log: CsvLog::open(&dir.join(EVAL_CSV))?,
            train_points: CsvLog::read_returns(&dir.join(TRAIN_CSV)),
            eval_points: CsvLog::read_returns(&dir.join(EVAL_CSV)),
            gif_writer: None,
        })
    }

    /// Appends a training episode's row.
    pub fn train_row(&mut self, row: &Row) -> Result<(), WriteError> {
        self.train_log.write(row)?;
        self.train_points.push((row.frame, row.episode_return));
        Ok(())
    }

    /// Appends an evaluation's row.
    pub fn eval_row(&mut self, row: &Row) -> Result<(), WriteError> {
        self.eval_log.write(row)?;
        self.eval_points.push((row.frame, row.episode_return));
        Ok(())
    }

    /// Redraws the learning curve (`curve.png`) from every row so far.
    pub fn redraw_curve(&self, title: &str) -> Result<(), PlotError> {
        let curve = Curve {
            title,
            eval: &self.eval_points,
            train: &self.train_points,
        };
        write_curve(&self.dir.join(CURVE_PNG), &curve)
    }

    /// Writes `eval.gif` on a background thread (GIF encoding, NeuQuant, takes seconds), after
    /// the previous one is done.
    pub fn write_gif(&mut self, recording: GifRecorder) {
        self.join_gif_writer();
        let path = self.dir.join(EVAL_GIF);
        self.gif_writer = std::thread::Builder::new()
            .name("gif-writer".into())
            .spawn(move || {
                // A GIF that cannot be written is not worth stopping training for.
                if let Err(e) = save_gif(&recording, &path) {
                    eprintln!("warning: {e}");
                }
            })
            .ok();
    }

    /// Waits for the GIF being written, if any.
    pub fn join_gif_writer(&mut self) {
        if let Some(h) = self.gif_writer.take() {
            let _ = h.join();
        }
    }
}

impl Drop for RunLogs {
    /// A run that ends on an error still lets its GIF finish (or fail and clean up): a
    /// process that exits under the writer left its temporary in the run directory.
    fn drop(&mut self) {
        self.join_gif_writer();
    }
}

/// Writes `recording` to `path` through a temporary directory beside it: dmc's writer makes its
/// own temporary name inside, and the directory goes whole on an error or a signal.
fn save_gif(recording: &GifRecorder, path: &Path) -> Result<(), String> {
    let fail = |e: &dyn std::fmt::Display| format!("writing {}: {e}", path.display());
    let staging = TempPath::create_dir_beside(path).map_err(|e| fail(&e))?;
    recording
        .save(&staging.path().join(EVAL_GIF))
        .map_err(|e| e.to_string())?;
    staging
        .persist_inner(Path::new(EVAL_GIF), path)
        .map_err(|e| fail(&e))
}
