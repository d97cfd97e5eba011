//! What to export from a run: the checkpoint (the run's last one by default), the policy
//! weights in it, and the metadata the run's configuration, counters, evaluation log and task
//! give.

use std::path::{Path, PathBuf};

use runtime::contract::{self, PolicyMetadata};
use tch::{Device, Tensor};

use super::error::ExportError;
use crate::agent::{AgentSpec, Policy};
use crate::checkpoint::{self, Checkpoint, CHECKPOINT_FILE};
use crate::config::Config;
use crate::csv_log::CsvLog;
use crate::obs_shape::ObsShape;
use crate::run_dir::EVAL_CSV;

/// A policy ready to export.
#[derive(Debug)]
pub struct ExportSource {
    /// The checkpoint it was read from.
    pub checkpoint: PathBuf,
    /// The run's configuration, as stored in the checkpoint.
    pub config: Config,
    /// Encoder and actor with the checkpoint's weights (f32, CPU).
    pub policy: Policy,
    /// The file's metadata.
    pub metadata: PolicyMetadata,
}

/// The checkpoint to export: `checkpoint` if given, else the run directory's (a run keeps one,
/// [`CHECKPOINT_FILE`], rewritten at every save, so it is the last).
pub fn checkpoint_path(
    run_dir: Option<&Path>,
    checkpoint: Option<&Path>,
) -> Result<PathBuf, ExportError> {
    match (checkpoint, run_dir) {
        (Some(file), _) => Ok(file.to_path_buf()),
        (None, Some(dir)) => {
            if !dir.is_dir() {
                return Err(ExportError::Source {
                    path: dir.to_path_buf(),
                    reason: "not a directory; pass a run directory (runs/<task>/<stamp>_s<seed>)"
                        .into(),
                });
            }
            let file = dir.join(CHECKPOINT_FILE);
            if !file.is_file() {
                return Err(ExportError::Source {
                    path: dir.to_path_buf(),
                    reason: format!(
                        "no {CHECKPOINT_FILE} in it: the run has not saved a checkpoint yet \
                         (they are written every `checkpoint_every_frames` and at the end), \
                         or this is not a run directory"
                    ),
                });
            }
            Ok(file)
        }
        (None, None) => Err(ExportError::Source {
            path: PathBuf::from("."),
            reason: "give a run directory (--run) or a checkpoint file (--checkpoint)".into(),
        }),
    }
}

/// Reads the checkpoint and builds the policy and its metadata. `run_dir` is where the
/// evaluation log is looked for (default: the checkpoint's folder).
pub fn load_source(
    run_dir: Option<&Path>,
    checkpoint: Option<&Path>,
) -> Result<ExportSource, ExportError> {
    let path = checkpoint_path(run_dir, checkpoint)?;
    let ckpt = checkpoint::load(&path)?;
    let config = Config::from_toml_str(&ckpt.state.config_toml, "its stored configuration")
        .map_err(|e| ExportError::Source {
            path: path.clone(),
            reason: format!("{e}; was it written by another d3rq version?"),
        })?;

    let def = dmc::suite::get(&config.task)?;
    let env = dmc::Env::new(def, &crate::env::xml_dir())?;
    let bounds = env.action_spec();
    let obs = crate::env::obs_shape_of(&config, &env);
    let spec = AgentSpec::from_config(&config, obs, bounds.len()).exported();
    let mut policy = Policy::new(spec, Device::Cpu);
    copy_policy_weights(&mut policy, &ckpt, &path, &config)?;

    let frames_trained = ckpt.state.counters.global_step * config.action_repeat as u64;
    let log_dir = match run_dir {
        Some(d) => d.to_path_buf(),
        None => path.parent().map(Path::to_path_buf).unwrap_or_default(),
    };
    // The evaluation of these very weights when there is one: with evaluations beside
    // training (`--actors N`), the one of the checkpoint's frame is logged after it.
    let eval_csv = log_dir.join(EVAL_CSV);
    let last_eval_return = last_eval_return(&eval_csv, Some(frames_trained))
        .or_else(|| last_eval_return(&eval_csv, ckpt.state.last_eval_frame));
    let metadata = policy_metadata(&config, obs, bounds, frames_trained, last_eval_return);
    Ok(ExportSource {
        checkpoint: path,
        config,
        policy,
        metadata,
    })
}

/// Copies the encoder and actor tensors of `ckpt` into `policy`, naming a missing or
/// mis-shaped one.
fn copy_policy_weights(
    policy: &mut Policy,
    ckpt: &Checkpoint,
    path: &Path,
    config: &Config,
) -> Result<(), ExportError> {
    let mut snapshot: Vec<(String, Tensor)> = Vec::new();
    for (name, mine) in policy.named_weights() {
        let Some(stored) = ckpt.tensor(&name) else {
            return Err(ExportError::Source {
                path: path.to_path_buf(),
                reason: format!(
                    "no tensor `{name}` in the checkpoint, which a {:?}-observation policy \
                     for {} needs; is it a d3rq checkpoint of this version?",
                    config.obs, config.task
                ),
            });
        };
        if stored.size() != mine.size() {
            return Err(ExportError::Source {
                path: path.to_path_buf(),
                reason: format!(
                    "tensor `{name}` has shape {:?}, but {} with {:?} observations and this \
                     configuration needs {:?}; the task's model or the configuration changed \
                     since the run",
                    stored.size(),
                    config.task,
                    config.obs,
                    mine.size()
                ),
            });
        }
        snapshot.push((name, stored.shallow_clone()));
    }
    policy.load_snapshot(&snapshot)?;
    Ok(())
}

/// Mean return of the evaluation at `last_eval_frame` in `eval_csv`; `None` when there is
/// no such frame or the log lacks it.
fn last_eval_return(eval_csv: &Path, last_eval_frame: Option<u64>) -> Option<f64> {
    let frame = last_eval_frame?;
    CsvLog::read_returns(eval_csv)
        .iter()
        .rev()
        .find(|(f, _)| *f == frame)
        .map(|&(_, r)| r)
        .filter(|r| r.is_finite())
}

/// The metadata of a policy a run of `config` acts with: its task, observation, action
/// repeat and `bounds`, trained for `frames_trained` (what `trainer export` writes, and what the
/// learner publishes with each policy version).
pub fn policy_metadata(
    config: &Config,
    obs: ObsShape,
    bounds: &dmc::ActionSpec,
    frames_trained: u64,
    last_eval_return: Option<f64>,
) -> PolicyMetadata {
    let (obs_kind, obs_shape, frame_stack) = obs.contract_form();
    PolicyMetadata {
        task: config.task.clone(),
        obs_kind,
        obs_shape,
        frame_stack,
        action_repeat: config.action_repeat as u32,
        action_low: bounds.minimum.iter().map(|&v| v as f32).collect(),
        action_high: bounds.maximum.iter().map(|&v| v as f32).collect(),
        frames_trained,
        last_eval_return,
        version: contract::PROJECT_VERSION.to_string(),
    }
}
