//! The flags every subcommand shares to build a configuration.

use std::path::PathBuf;

use clap::Args;
use toml::{Table, Value};

use trainer::config::{UserLayers, MAX_TOML_INTEGER};

/// Configuration flags: named ones for the common keys, `--set key=value` for every key.
#[derive(Debug, Clone, Args, Default)]
pub struct ConfigArgs {
    /// DMC task, e.g. cartpole_swingup.
    #[arg(long)]
    pub task: Option<String>,
    /// Observation mode.
    #[arg(long, value_parser = ["pixels", "state"])]
    pub obs: Option<String>,
    /// Critic: D3rQ's distributional one or DrQ-v2's scalar baseline.
    #[arg(long, value_parser = ["distributional", "scalar"])]
    pub critic: Option<String>,
    /// Random seed.
    #[arg(long, value_parser = toml_integer)]
    pub seed: Option<u64>,
    /// Total training frames (agent steps × action repeat).
    #[arg(long, value_parser = toml_integer)]
    pub frames: Option<u64>,
    /// Where run directories go (default runs/).
    #[arg(long)]
    pub runs_dir: Option<PathBuf>,
    /// Compute device.
    #[arg(long, value_parser = ["cpu", "cuda", "auto"])]
    pub device: Option<String>,
    /// libtorch intra-op threads (0: libtorch's default).
    #[arg(long, value_parser = toml_count)]
    pub threads: Option<usize>,
    /// Local actor threads (1: DrQ-v2's synchronous loop; 0 with --broker: remote actors only).
    #[arg(long, value_parser = toml_count)]
    pub actors: Option<usize>,
    /// Keep the replay in checkpoints so resume continues it.
    #[arg(long)]
    pub save_replay: bool,
    /// The same seed and config give the same train.csv and eval.csv (timing columns aside)
    /// on the same machine: batches are sampled on the learner's thread when it updates
    /// (`prefetch_batches = 0`) rather than ahead of it. One actor only (`--actors 1`).
    #[arg(long)]
    pub deterministic: bool,
    /// A TOML file of settings (same keys as `trainer config` prints).
    #[arg(long = "config", value_name = "FILE")]
    pub file: Option<PathBuf>,
    /// Any key: --set batch_size=64 --set stddev_schedule='linear(1,0.1,5000)'.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
}

impl ConfigArgs {
    /// The named flags as a TOML table (applied after `--set`).
    pub fn flags(&self) -> Table {
        let mut t = Table::new();
        let mut put = |k: &str, v: Option<Value>| {
            if let Some(v) = v {
                t.insert(k.to_string(), v);
            }
        };
        put("task", self.task.clone().map(Value::String));
        put("obs", self.obs.clone().map(Value::String));
        put("critic", self.critic.clone().map(Value::String));
        // The parsers keep every number within i64 (TOML's integers): no cast wraps.
        put("seed", self.seed.map(|s| Value::Integer(s as i64)));
        put(
            "train_frames",
            self.frames.map(|f| Value::Integer(f as i64)),
        );
        put(
            "runs_dir",
            self.runs_dir
                .as_ref()
                .map(|p| Value::String(p.display().to_string())),
        );
        put("device", self.device.clone().map(Value::String));
        put("threads", self.threads.map(|n| Value::Integer(n as i64)));
        put("actors", self.actors.map(|n| Value::Integer(n as i64)));
        put(
            "save_replay",
            self.save_replay.then_some(Value::Boolean(true)),
        );
        put(
            "prefetch_batches",
            self.deterministic.then_some(Value::Integer(0)),
        );
        t
    }

    /// All user layers.
    pub fn layers(&self) -> UserLayers {
        UserLayers {
            file: self.file.clone(),
            sets: self.sets.clone(),
            flags: self.flags(),
        }
    }
}

/// A whole number a TOML layer can hold (0 to `i64::MAX`): the named flags become TOML values,
/// and a larger `u64` would wrap to a negative one (`--frames 18446744073709551615` was -1).
fn toml_integer(s: &str) -> Result<u64, String> {
    let max = MAX_TOML_INTEGER;
    match s.trim().parse::<u64>() {
        Ok(v) if v <= max => Ok(v),
        _ => Err(format!("`{s}` is not a whole number from 0 to {max}")),
    }
}

/// [`toml_integer`] for counts.
fn toml_count(s: &str) -> Result<usize, String> {
    toml_integer(s).and_then(|v| usize::try_from(v).map_err(|e| e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_beyond_toml_integers_are_refused_not_wrapped() {
        let e = toml_integer("18446744073709551615").unwrap_err();
        assert!(e.contains("from 0 to 9223372036854775807"), "{e}");
        assert!(toml_integer("-1").is_err());
        assert_eq!(toml_integer("9223372036854775807"), Ok(i64::MAX as u64));
        assert_eq!(toml_count("4"), Ok(4));
    }
}
