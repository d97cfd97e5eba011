//! Reading evaluation curves: a run directory's `eval.csv` (with the task, critic and observation
//! kind from its `config.toml`), and a published reference in DrQ-v2's curve format (columns
//! `agent, task, seed, frame, episode_reward`, any others ignored, e.g. pandas' index and `hour`).

use std::collections::BTreeMap;
use std::path::Path;

use crate::config::{Config, CriticKind, ObsMode};
use crate::run_dir::{CONFIG_FILE, EVAL_CSV};

use super::CompareError;

/// One seed's evaluation curve and the group it belongs to.
#[derive(Debug, Clone, PartialEq)]
pub struct SeedCurve {
    /// What the seeds of one group share, as shown in legends and tables.
    pub group: String,
    /// The seed (a run's `seed`, a reference's `seed` column).
    pub seed: String,
    /// (frame, mean evaluation return), sorted by frame, one point per frame.
    pub points: Vec<(u64, f64)>,
    /// The task, to pick matching reference rows.
    pub task: String,
}

/// The legend name of our runs' group: same task, critic and observation kind.
pub fn run_group(task: &str, critic: CriticKind, obs: ObsMode) -> String {
    let agent = match critic {
        CriticKind::Distributional => "D3rQ",
        CriticKind::Scalar => "DrQ-v2 critic (scalar)",
    };
    let obs = match obs {
        ObsMode::Pixels => "pixels",
        ObsMode::State => "state",
    };
    format!("{agent}, {obs}, {task}")
}

/// Reads the curve of the run in `dir`.
pub fn load_run(dir: &Path) -> Result<SeedCurve, CompareError> {
    let config_path = dir.join(CONFIG_FILE);
    if !config_path.exists() {
        return Err(CompareError::NotARun {
            path: dir.to_path_buf(),
        });
    }
    let config = Config::from_file(&config_path).map_err(|e| CompareError::Config {
        path: config_path.clone(),
        reason: e.to_string(),
    })?;
    let eval_path = dir.join(EVAL_CSV);
    let rows = read_csv(&eval_path, &["frame", "episode_return"])?;
    let mut points = Vec::with_capacity(rows.len());
    for (line, cells) in rows {
        let frame = parse_frame(&eval_path, line, &cells[0])?;
        let ret = parse_return(&eval_path, line, &cells[1])?;
        points.push((frame, ret));
    }
    if points.is_empty() {
        return Err(CompareError::Empty {
            path: eval_path,
            what: "no evaluation yet (the first runs at frame 0, when training starts)".into(),
        });
    }
    Ok(SeedCurve {
        group: run_group(&config.task, config.critic, config.obs),
        seed: config.seed.to_string(),
        points: sorted_unique(points),
        task: config.task,
    })
}

/// Reads a reference CSV: one curve per (agent, task, seed); only tasks in `tasks` are kept
/// (all when `tasks` is empty).
pub fn load_reference(path: &Path, tasks: &[String]) -> Result<Vec<SeedCurve>, CompareError> {
    let rows = read_csv(path, &["agent", "task", "seed", "frame", "episode_reward"])?;
    let mut curves: BTreeMap<(String, String, String), Vec<(u64, f64)>> = BTreeMap::new();
    for (line, cells) in rows {
        let [agent, task, seed, frame, ret] =
            <[String; 5]>::try_from(cells).map_err(|_| CompareError::Malformed {
                path: path.to_path_buf(),
                line,
                reason: "missing cells".into(),
            })?;
        if !tasks.is_empty() && !tasks.contains(&task) {
            continue;
        }
        let frame = parse_frame(path, line, &frame)?;
        let ret = parse_return(path, line, &ret)?;
        curves
            .entry((agent, task, seed))
            .or_default()
            .push((frame, ret));
    }
    if curves.is_empty() {
        let what = if tasks.is_empty() {
            "no rows".to_string()
        } else {
            format!("no rows for task {}", tasks.join(", "))
        };
        return Err(CompareError::Empty {
            path: path.to_path_buf(),
            what,
        });
    }
    Ok(curves
        .into_iter()
        .map(|((agent, task, seed), points)| SeedCurve {
            group: format!("{agent} (published), {task}"),
            seed,
            points: sorted_unique(points),
            task,
        })
        .collect())
}

/// Sorts by frame; of repeated frames the last row wins (a resumed run re-evaluates).
fn sorted_unique(mut points: Vec<(u64, f64)>) -> Vec<(u64, f64)> {
    points.reverse();
    points.sort_by_key(|p| p.0); // stable: the last row of a frame comes first
    points.dedup_by_key(|p| p.0);
    points
}

fn parse_frame(path: &Path, line: u64, cell: &str) -> Result<u64, CompareError> {
    // pandas may write whole frame numbers as floats ("20000.0").
    let frame = cell.trim().parse::<u64>().ok().or_else(|| {
        let f = cell.trim().parse::<f64>().ok()?;
        (f >= 0.0 && f.fract() == 0.0 && f < 1e15).then_some(f as u64)
    });
    frame.ok_or_else(|| CompareError::Malformed {
        path: path.to_path_buf(),
        line,
        reason: format!("frame {cell:?} is not a whole number"),
    })
}

fn parse_return(path: &Path, line: u64, cell: &str) -> Result<f64, CompareError> {
    match cell.trim().parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(CompareError::Malformed {
            path: path.to_path_buf(),
            line,
            reason: format!("return {cell:?} is not a finite number"),
        }),
    }
}

/// The cells of `columns` (by header name) of every data row, with its line number. A last
/// row with fewer cells than the header (a write cut short by a kill) is left out.
fn read_csv(path: &Path, columns: &[&str]) -> Result<Vec<(u64, Vec<String>)>, CompareError> {
    let io = |source| CompareError::Read {
        path: path.to_path_buf(),
        source,
    };
    let file = std::fs::File::open(path).map_err(io)?;
    let mut reader = csv::ReaderBuilder::new().flexible(true).from_reader(file);
    let malformed = |line: u64, reason: String| CompareError::Malformed {
        path: path.to_path_buf(),
        line,
        reason,
    };
    let header = reader
        .headers()
        .map_err(|e| malformed(1, e.to_string()))?
        .clone();
    let mut index = Vec::with_capacity(columns.len());
    for name in columns {
        let i = header
            .iter()
            .position(|h| h.trim() == *name)
            .ok_or_else(|| {
                malformed(
                    1,
                    format!(
                        "no column {name:?} in the header (expected {})",
                        columns.join(", ")
                    ),
                )
            })?;
        index.push(i);
    }
    let mut rows = Vec::new();
    // (line, cells) of a row shorter than the header: allowed only as the last row.
    let mut short: Option<(u64, usize)> = None;
    for record in reader.records() {
        let record = record.map_err(|e| {
            let line = e.position().map_or(0, |p| p.line());
            malformed(line, e.to_string())
        })?;
        if let Some((line, cells)) = short {
            return Err(malformed(
                line,
                format!("{cells} cells, the header has {}", header.len()),
            ));
        }
        let line = record.position().map_or(0, |p| p.line());
        if record.len() < header.len() {
            short = Some((line, record.len()));
            continue;
        }
        rows.push((line, index.iter().map(|&i| record[i].to_string()).collect()));
    }
    Ok(rows)
}
