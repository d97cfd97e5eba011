//! The flags every subcommand shares to build a configuration.

use std::path::PathBuf;

use clap::Args;
use toml::{Table, Value};

use trainer::config::UserLayers;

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
    #[arg(long)]
    pub seed: Option<u64>,
    /// Total training frames (agent steps × action repeat).
    #[arg(long)]
    pub frames: Option<u64>,
    /// Where run directories go (default runs/).
    #[arg(long)]
    pub runs_dir: Option<PathBuf>,
    /// Compute device.
    #[arg(long, value_parser = ["cpu", "cuda", "auto"])]
    pub device: Option<String>,
    /// libtorch intra-op threads (0: libtorch's default).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Local actor threads (1: DrQ-v2's synchronous loop; 0 with --broker: remote actors only).
    #[arg(long)]
    pub actors: Option<usize>,
    /// Keep the replay in checkpoints so resume continues it.
    #[arg(long)]
    pub save_replay: bool,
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
