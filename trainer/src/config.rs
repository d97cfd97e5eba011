//! The training configuration: D3RQ.md's defaults, DrQ-v2's difficulty overlays and per-task
//! overrides, a user TOML file, `--set key=value` pairs and named flags, merged in that order
//! into one validated [`Config`] that is written to the run directory, its keys grouped in
//! sections ([`sections`]).

mod sections;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use toml::{Table, Value};

use crate::schedule::Schedule;

/// The defaults, embedded so the binary needs no files beside it.
pub const DEFAULTS_TOML: &str = include_str!("../config/defaults.toml");
/// Difficulty overlays and per-task overrides.
pub const OVERLAYS_TOML: &str = include_str!("../config/overlays.toml");

/// What the agent observes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ObsMode {
    /// Stacked 84×84 RGB frames through the conv encoder.
    Pixels,
    /// The task's proprioceptive state vector, no encoder.
    State,
}

/// Which critic the agent learns.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CriticKind {
    /// D3rQ: categorical (C51) double critic.
    Distributional,
    /// DrQ-v2: scalar double critic with an MSE loss.
    Scalar,
}

// The device, precision and kernel choices are the device's questions (CPU probing included);
// the config holds them under these names.
pub use crate::device::{cpu_has_native_bf16, ConvKernels, DeviceChoice, Precision};

/// DrQ-v2's task difficulty, which sets the noise schedule and the training length.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Difficulty {
    /// Looked up in DrQ-v2's task table.
    Auto,
    /// 1.1M frames, σ from 1.0 to 0.1 over 100k steps.
    Easy,
    /// 3.1M frames, σ from 1.0 to 0.1 over 500k steps.
    Medium,
    /// 30.1M frames, σ from 1.0 to 0.1 over 2M steps.
    Hard,
}

impl Difficulty {
    fn key(self) -> &'static str {
        match self {
            Difficulty::Auto => "auto",
            Difficulty::Easy => "easy",
            Difficulty::Medium => "medium",
            Difficulty::Hard => "hard",
        }
    }
}

/// The largest |v_min|, |v_max| and |r_max|.
pub const MAX_SUPPORT: f64 = 1e12;

/// Every setting of a training run. Field names are the TOML keys (each in its section of
/// [`sections::SECTIONS`]) and the `--set` keys (`section.key` or `key`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)] // each key is documented in config/defaults.toml
pub struct Config {
    pub task: String,
    pub obs: ObsMode,
    pub critic: CriticKind,
    pub seed: u64,
    pub difficulty: Difficulty,
    pub train_frames: u64,
    pub seed_frames: u64,
    pub eval_every_frames: u64,
    pub eval_episodes: usize,
    pub checkpoint_every_frames: u64,
    pub action_repeat: usize,
    pub frame_stack: usize,
    pub discount: f64,
    pub nstep: usize,
    pub batch_size: usize,
    pub lr: f64,
    pub feature_dim: usize,
    pub hidden_dim: usize,
    pub critic_tau: f64,
    pub update_every_steps: u64,
    pub stddev_schedule: String,
    pub stddev_clip: f64,
    pub num_atoms: usize,
    pub v_min: f64,
    pub r_max: f64,
    /// Upper end of the support; absent means `r_max · action_repeat / (1 − discount)`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub v_max: Option<f64>,
    pub replay_capacity: usize,
    pub prefetch_batches: usize,
    pub save_replay: bool,
    pub actors: usize,
    pub actor_sync_every: u64,
    /// Pixel actors step and render in child processes (`--actors N`, N > 1). Absent in
    /// runs written before it existed: threads.
    #[serde(default)]
    pub actor_processes: bool,
    /// Seconds an actor's env process may take to answer a reset or step before it is called
    /// hung: it is killed and the run stops with a checkpoint (building its env may take dmc's
    /// `ProcessOptions::DEFAULT_START_TIMEOUT`). Absent in older runs: 60.
    #[serde(default = "default_worker_timeout_seconds")]
    pub worker_timeout_seconds: f64,
    pub device: DeviceChoice,
    pub threads: usize,
    pub precision: Precision,
    pub mlp_precision: Precision,
    pub channels_last: bool,
    /// Absent in runs written before it existed: auto.
    #[serde(default)]
    pub conv_kernels: ConvKernels,
    pub runs_dir: PathBuf,
    pub save_gif: bool,
}

fn default_worker_timeout_seconds() -> f64 {
    dmc::ProcessOptions::DEFAULT_REPLY_TIMEOUT.as_secs_f64()
}

/// Why a configuration could not be built.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// A TOML source did not parse.
    #[error("{source_name}: {message}")]
    Parse {
        /// Which layer (file path, `--set`, ...).
        source_name: String,
        /// The parser's message.
        message: String,
    },
    /// A config file could not be read.
    #[error("cannot read config file {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A `--set` argument was not `key=value`.
    #[error("--set `{0}` is not key=value (example: --set batch_size=64)")]
    SetSyntax(String),
    /// The merged table did not match [`Config`] (unknown key, wrong type).
    #[error("invalid configuration: {0} (run `trainer config` to print every key with its value)")]
    Schema(String),
    /// A value is out of range.
    #[error("invalid value for `{key}`: {reason}")]
    Value {
        /// The key.
        key: &'static str,
        /// What is wrong and what is allowed.
        reason: String,
    },
    /// The task is not one of the Control Suite's.
    #[error("{0}; pass --task with one of them")]
    UnknownTask(String),
    /// The task has no DrQ-v2 difficulty and none was given.
    #[error(
        "task `{0}` is not in DrQ-v2's difficulty table; pass --set difficulty=easy|medium|hard"
    )]
    UnknownDifficulty(String),
}

/// The user's layers on top of the built-in defaults and overlays.
#[derive(Debug, Default, Clone)]
pub struct UserLayers {
    /// `--config FILE`.
    pub file: Option<PathBuf>,
    /// `--set key=value`, in order.
    pub sets: Vec<String>,
    /// Named flags (`--seed`, `--frames`, ...), already as TOML values; applied last.
    pub flags: Table,
}

fn parse_table(text: &str, source_name: &str) -> Result<Table, ConfigError> {
    text.parse::<Table>().map_err(|e| ConfigError::Parse {
        source_name: source_name.to_string(),
        message: e.to_string(),
    })
}

/// Parses the value of `--set key=value`: a TOML value if it is one (`64`, `1e-4`, `true`,
/// `"text"`), otherwise the raw text as a string (`linear(1,0.1,5)`, `walker_walk`).
fn parse_set_value(raw: &str) -> Value {
    match format!("v = {raw}").parse::<Table>() {
        Ok(mut t) => t
            .remove("v")
            .unwrap_or_else(|| Value::String(raw.to_string())),
        Err(_) => Value::String(raw.to_string()),
    }
}

/// Parses one `key=value` argument.
pub fn parse_set(arg: &str) -> Result<(String, Value), ConfigError> {
    let (key, value) = arg
        .split_once('=')
        .ok_or_else(|| ConfigError::SetSyntax(arg.to_string()))?;
    let key = key.trim();
    if key.is_empty() {
        return Err(ConfigError::SetSyntax(arg.to_string()));
    }
    Ok((sections::flat_key(key)?, parse_set_value(value.trim())))
}

/// toml's messages span lines (`...\nin `key`\n`); the CLI prints one line.
fn one_line(message: &str) -> String {
    message.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// The largest whole number a TOML layer holds (its integers are signed 64-bit).
pub const MAX_TOML_INTEGER: u64 = i64::MAX as u64;

/// A schema error in one line; serde's "invalid value: integer `-1`, expected u64 in `key`"
/// (a negative count, or a number too large for TOML, which `--set` passes on as a string)
/// becomes the range the key takes.
fn schema_error(e: &toml::de::Error) -> ConfigError {
    let text = one_line(&e.to_string());
    let unsigned = text.contains("expected u64") || text.contains("expected usize");
    let key = text
        .rsplit_once(" in `")
        .and_then(|(_, k)| k.strip_suffix('`'))
        .filter(|_| unsigned && (text.contains("integer `") || text.contains("string \"")));
    match key {
        Some(key) => {
            let after = |open: &str, close: char| {
                text.split_once(open)
                    .and_then(|(_, rest)| rest.split(close).next())
            };
            let given = after("integer `", '`')
                .or_else(|| after("string \"", '"'))
                .unwrap_or("?");
            ConfigError::Schema(format!(
                "`{key}` = {given}: must be a whole number from 0 to {MAX_TOML_INTEGER}"
            ))
        }
        None => ConfigError::Schema(text),
    }
}

/// Copies `layer` over `base`, key by key (the config is flat). `v_max = "auto"` removes the key.
fn merge(base: &mut Table, layer: &Table) {
    for (k, v) in layer {
        if k == "v_max" && v.as_str() == Some("auto") {
            base.remove(k);
        } else {
            base.insert(k.clone(), v.clone());
        }
    }
}

fn task_matches(pattern: &str, task: &str) -> bool {
    match pattern.strip_suffix('*') {
        Some(prefix) => task.starts_with(prefix),
        None => pattern == task,
    }
}

/// The difficulty DrQ-v2 gives `task`, if it lists it.
pub fn difficulty_of(task: &str) -> Option<Difficulty> {
    let overlays = parse_table(OVERLAYS_TOML, "overlays.toml").ok()?;
    let table = overlays.get("difficulty")?.as_table()?;
    for (name, d) in [
        ("easy", Difficulty::Easy),
        ("medium", Difficulty::Medium),
        ("hard", Difficulty::Hard),
    ] {
        let listed = table
            .get(name)
            .and_then(|t| t.get("tasks"))
            .and_then(Value::as_array)
            .is_some_and(|tasks| tasks.iter().any(|t| t.as_str() == Some(task)));
        if listed {
            return Some(d);
        }
    }
    None
}

impl Config {
    /// Builds the configuration from the built-in layers and the user's.
    pub fn resolve(user: &UserLayers) -> Result<Config, ConfigError> {
        let mut user_table = Table::new();
        if let Some(path) = &user.file {
            let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
                path: path.clone(),
                source,
            })?;
            let name = path.display().to_string();
            merge(
                &mut user_table,
                &sections::flatten(parse_table(&text, &name)?, &name)?,
            );
        }
        for arg in &user.sets {
            let (k, v) = parse_set(arg)?;
            let mut one = Table::new();
            one.insert(k, v);
            merge(&mut user_table, &one);
        }
        merge(&mut user_table, &user.flags);

        let mut table = sections::flatten(
            parse_table(DEFAULTS_TOML, "defaults.toml")?,
            "defaults.toml",
        )?;
        let overlays = parse_table(OVERLAYS_TOML, "overlays.toml")?;
        let task = user_table
            .get("task")
            .or_else(|| table.get("task"))
            .and_then(Value::as_str)
            .unwrap_or_default()
            .to_string();
        // dmc's message names the known tasks.
        dmc::suite::get(&task).map_err(|e| ConfigError::UnknownTask(e.to_string()))?;
        let requested: Difficulty = user_table
            .get("difficulty")
            .cloned()
            .map(|v| v.try_into::<Difficulty>())
            .transpose()
            .map_err(|e| ConfigError::Schema(format!("difficulty: {e}")))?
            .unwrap_or(Difficulty::Auto);
        let difficulty = match requested {
            Difficulty::Auto => {
                difficulty_of(&task).ok_or_else(|| ConfigError::UnknownDifficulty(task.clone()))?
            }
            d => d,
        };
        if let Some(Value::Table(overlay)) = overlays
            .get("difficulty")
            .and_then(|d| d.get(difficulty.key()))
        {
            let mut overlay = overlay.clone();
            overlay.remove("tasks");
            merge(&mut table, &overlay);
        }
        if let Some(Value::Table(per_task)) = overlays.get("task") {
            // Prefix patterns first, exact names last, so the most specific wins.
            let mut matching: Vec<(&String, &Value)> = per_task
                .iter()
                .filter(|(pattern, _)| task_matches(pattern, &task))
                .collect();
            matching.sort_by_key(|(pattern, _)| !pattern.ends_with('*'));
            for (_, v) in matching {
                if let Value::Table(t) = v {
                    merge(&mut table, t);
                }
            }
        }
        merge(&mut table, &user_table);
        table.insert("difficulty".into(), Value::String(difficulty.key().into()));

        let config: Config = Value::Table(table)
            .try_into()
            .map_err(|e: toml::de::Error| schema_error(&e))?;
        config.validate()?;
        Ok(config)
    }

    /// Reads a resolved configuration (a run directory's `config.toml`).
    pub fn from_file(path: &Path) -> Result<Config, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_toml_str(&text, &path.display().to_string())
    }

    /// Parses a resolved configuration from TOML text, in sections or flat (as runs wrote it
    /// before the sections); `source_name` names it in errors.
    pub fn from_toml_str(text: &str, source_name: &str) -> Result<Config, ConfigError> {
        let flat = sections::flatten(parse_table(text, source_name)?, source_name)?;
        let config: Config = Value::Table(flat)
            .try_into()
            .map_err(|e: toml::de::Error| ConfigError::Parse {
                source_name: source_name.to_string(),
                message: one_line(&e.to_string()),
            })?;
        config.validate()?;
        Ok(config)
    }

    /// Applies `--set` pairs and flags on top of a resolved configuration (used by resume).
    pub fn with_overrides(&self, sets: &[String], flags: &Table) -> Result<Config, ConfigError> {
        let mut table = match Value::try_from(self) {
            Ok(Value::Table(t)) => t,
            Ok(_) | Err(_) => {
                return Err(ConfigError::Schema(
                    "the configuration does not serialise".into(),
                ))
            }
        };
        for arg in sets {
            let (k, v) = parse_set(arg)?;
            let mut one = Table::new();
            one.insert(k, v);
            merge(&mut table, &one);
        }
        merge(&mut table, flags);
        let config: Config = Value::Table(table)
            .try_into()
            .map_err(|e: toml::de::Error| schema_error(&e))?;
        config.validate()?;
        Ok(config)
    }

    /// The resolved configuration as TOML in sections, `v_max` filled in.
    pub fn to_toml(&self) -> String {
        let mut resolved = self.clone();
        resolved.v_max = Some(self.v_max());
        // Serialising a struct of plain fields cannot fail.
        match Value::try_from(&resolved) {
            Ok(Value::Table(flat)) => sections::to_sectioned_toml(&flat),
            _ => String::new(),
        }
    }

    /// Upper end of the value support.
    pub fn v_max(&self) -> f64 {
        self.v_max.unwrap_or_else(|| {
            let v = self.r_max * self.action_repeat as f64 / (1.0 - self.discount);
            // 2 / (1 − 0.99) is 199.99999999999983 in floating point; keep the written value
            // readable (a support bound needs no more than micro precision).
            (v * 1e6).round() / 1e6
        })
    }

    /// The parsed exploration schedule.
    pub fn schedule(&self) -> Result<Schedule, ConfigError> {
        self.stddev_schedule
            .parse()
            .map_err(|e: crate::schedule::ScheduleError| ConfigError::Value {
                key: "stddev_schedule",
                reason: e.to_string(),
            })
    }

    /// How long an env worker process may take to answer (`worker_timeout_seconds`); a value
    /// out of range (a `Config` built without [`Config::validate`]) means the default.
    pub fn worker_timeout(&self) -> std::time::Duration {
        runtime::flags::Seconds::positive(self.worker_timeout_seconds)
            .map_or(dmc::ProcessOptions::DEFAULT_REPLY_TIMEOUT, |s| s.duration())
    }

    /// Agent steps of uniform random acting before learning starts.
    pub fn seed_steps(&self) -> u64 {
        self.seed_frames / self.action_repeat as u64
    }

    /// Agent steps of the whole run.
    pub fn train_steps(&self) -> u64 {
        self.train_frames / self.action_repeat as u64
    }

    /// Checks ranges; every message names the key and what is allowed.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let bad = |key: &'static str, reason: &str| {
            Err(ConfigError::Value {
                key,
                reason: reason.to_string(),
            })
        };
        if self.task.is_empty() {
            return bad("task", "empty; give a DMC task such as cartpole_swingup");
        }
        if self.action_repeat == 0 {
            return bad("action_repeat", "must be at least 1");
        }
        if self.frame_stack == 0 {
            return bad("frame_stack", "must be at least 1");
        }
        if !(self.discount > 0.0 && self.discount < 1.0) {
            return bad("discount", "must be in (0, 1)");
        }
        if self.nstep == 0 {
            return bad("nstep", "must be at least 1");
        }
        if self.batch_size == 0 {
            return bad("batch_size", "must be at least 1");
        }
        if !(self.lr > 0.0 && self.lr.is_finite()) {
            return bad("lr", "must be a positive number");
        }
        if self.feature_dim == 0 || self.hidden_dim == 0 {
            return bad(
                "feature_dim",
                "feature_dim and hidden_dim must be at least 1",
            );
        }
        if !(self.critic_tau > 0.0 && self.critic_tau <= 1.0) {
            return bad("critic_tau", "must be in (0, 1]");
        }
        if self.update_every_steps == 0 {
            return bad("update_every_steps", "must be at least 1");
        }
        if !(self.stddev_clip >= 0.0 && self.stddev_clip.is_finite()) {
            return bad("stddev_clip", "must be a non-negative number");
        }
        self.schedule()?;
        if self.num_atoms < 2 {
            return bad("num_atoms", "must be at least 2");
        }
        if !(self.r_max.is_finite() && self.r_max.abs() <= MAX_SUPPORT) {
            return bad(
                "r_max",
                &format!("must be a number within ±{MAX_SUPPORT:e}"),
            );
        }
        let v_max = self.v_max();
        if !(v_max.is_finite() && self.v_min.is_finite() && v_max > self.v_min) {
            return bad("v_max", "must be finite and greater than v_min");
        }
        if self.replay_capacity < self.nstep + self.frame_stack + 1 {
            return bad(
                "replay_capacity",
                "must hold more than nstep + frame_stack steps",
            );
        }
        if self.actor_sync_every == 0 {
            return bad("actor_sync_every", "must be at least 1");
        }
        if let Err(mut e) = runtime::flags::Seconds::positive(self.worker_timeout_seconds) {
            // 1e30 as written, not as its 31 digits.
            let v = self.worker_timeout_seconds;
            if v.abs() >= 1e6 {
                e.value = format!("{v:e}");
            }
            return bad("worker_timeout_seconds", &e.to_string());
        }
        if self.eval_every_frames == 0 || self.checkpoint_every_frames == 0 {
            return bad(
                "eval_every_frames",
                "eval_every_frames and checkpoint_every_frames must be at least 1",
            );
        }
        // Sizes that allocate (networks, batches, the replay, threads) are bounded here, so a
        // typo is a config error naming the key rather than an allocation abort in libtorch.
        // The limits are far beyond any DrQ-v2 setting (batch 256, hidden 1024, 51 atoms, a
        // 1 M replay).
        let sizes = [
            ("action_repeat", self.action_repeat, 1_000),
            ("frame_stack", self.frame_stack, 64),
            ("nstep", self.nstep, 1_000),
            ("batch_size", self.batch_size, 65_536),
            ("feature_dim", self.feature_dim, 65_536),
            ("hidden_dim", self.hidden_dim, 65_536),
            ("num_atoms", self.num_atoms, 100_000),
            ("replay_capacity", self.replay_capacity, 1_000_000_000),
            ("prefetch_batches", self.prefetch_batches, 64),
            ("actors", self.actors, 1_024),
            ("threads", self.threads, 1_024),
            ("eval_episodes", self.eval_episodes, 100_000),
        ];
        for (key, value, max) in sizes {
            if value > max {
                return bad(
                    key,
                    &format!("{value} is more than the {max} this build allows"),
                );
            }
        }
        // The critic's support is computed in f32: its bounds must be well inside f32's range.
        if self.v_min.abs() > MAX_SUPPORT || v_max.abs() > MAX_SUPPORT {
            return bad(
                "v_max",
                &format!("v_min and v_max must lie within ±{MAX_SUPPORT:e} (the support is f32)"),
            );
        }
        if self.lr > 1.0 || self.stddev_clip > 1e3 {
            return bad("lr", "lr must be at most 1 and stddev_clip at most 1000");
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_flat_config_of_an_earlier_run_reads_and_is_written_back_in_sections() {
        // `trainer config --task walker_walk --set seed=7` of the trainer before the sections.
        let flat = include_str!("../tests/fixtures/config_flat_20261224.toml");
        let old = Config::from_toml_str(flat, "config.toml").unwrap();
        let now = resolve(&["task=walker_walk", "seed=7"]).unwrap();
        // It wrote v_max out (derived when not given); the rest is what resolves today.
        assert_eq!(
            Config {
                v_max: None,
                ..old.clone()
            },
            now
        );
        assert_eq!(old.v_max(), now.v_max());
        let written = old.to_toml();
        assert!(written.starts_with("[run]\n"), "{written}");
        assert!(
            written.contains("[agent]\n") && written.contains("[compute]\n"),
            "{written}"
        );
        assert_eq!(Config::from_toml_str(&written, "config.toml").unwrap(), old);
        // The same key through its section.
        let sectioned = resolve(&["agent.lr=0.5", "replay.replay_capacity=1000"]).unwrap();
        assert_eq!((sectioned.lr, sectioned.replay_capacity), (0.5, 1000));
        let e = resolve(&["replay.lr=0.5"]).unwrap_err().to_string();
        assert!(e.contains("`lr` belongs in `[agent]`"), "{e}");
    }

    #[test]
    fn conv_kernels_are_kept_as_chosen_and_checked() {
        // The run keeps the choice, so a resumed run picks again on its machine.
        let config = resolve(&[]).unwrap();
        assert_eq!(config.conv_kernels, ConvKernels::Auto);
        assert!(resolve(&["conv_kernels=\"fast\""]).is_err());
    }

    fn resolve(sets: &[&str]) -> Result<Config, ConfigError> {
        Config::resolve(&UserLayers {
            sets: sets.iter().map(|s| s.to_string()).collect(),
            ..Default::default()
        })
    }

    #[test]
    fn defaults_match_the_spec_table() {
        let c = resolve(&[]).unwrap();
        assert_eq!(c.task, "cartpole_swingup");
        assert_eq!(c.difficulty, Difficulty::Easy);
        assert_eq!(c.batch_size, 256);
        assert_eq!(c.nstep, 3);
        assert_eq!(c.lr, 1e-4);
        assert_eq!(c.stddev_clip, 0.2);
        assert_eq!(c.critic_tau, 0.01);
        assert_eq!(c.seed_steps(), 2000);
        assert_eq!(c.train_frames, 1_100_000);
        assert_eq!(c.replay_capacity, 1_000_000);
        assert!((c.v_max() - 200.0).abs() < 1e-9);
        assert_eq!(c.num_atoms, 51);
    }

    #[test]
    fn sizes_and_support_bounds_beyond_the_limits_are_refused_naming_the_key() {
        for (set, key) in [
            ("batch_size=100000", "batch_size"),
            ("hidden_dim=1000000", "hidden_dim"),
            ("replay_capacity=9223372036854775807", "replay_capacity"),
            ("threads=5000", "threads"),
            ("v_max=1e300", "v_max"),
            ("v_min=-1e300", "v_max"),
            ("r_max=1e300", "r_max"),
        ] {
            let e = resolve(&[set]).unwrap_err().to_string();
            assert!(e.contains(key), "{set}: {e}");
        }
        assert!(resolve(&["batch_size=65536", "hidden_dim=4096"]).is_ok());
    }

    #[test]
    fn an_unknown_task_is_named_with_the_known_ones() {
        let e = resolve(&["task=nope"]).unwrap_err().to_string();
        assert!(e.contains("unknown task 'nope'"), "{e}");
        assert!(
            e.contains("cartpole_swingup") && e.contains("walker_walk"),
            "{e}"
        );
        // DrQ-v2's cup_catch under the suite's name.
        let c = resolve(&["task=ball_in_cup_catch"]).unwrap();
        assert_eq!(c.difficulty, Difficulty::Easy);
        // A suite task without a DrQ-v2 difficulty still asks for one.
        let e = resolve(&["task=fish_swim"]).unwrap_err().to_string();
        assert!(e.contains("difficulty"), "{e}");
        assert_eq!(
            resolve(&["task=fish_swim", "difficulty=medium"])
                .unwrap()
                .difficulty,
            Difficulty::Medium
        );
    }

    #[test]
    fn difficulty_and_task_overrides_apply() {
        let c = resolve(&["task=walker_run"]).unwrap();
        assert_eq!(c.difficulty, Difficulty::Medium);
        assert_eq!(c.stddev_schedule, "linear(1.0,0.1,500000)");
        assert_eq!(c.train_frames, 3_100_000);
        assert_eq!((c.nstep, c.batch_size), (1, 512));
        let h = resolve(&["task=humanoid_run"]).unwrap();
        assert_eq!(h.difficulty, Difficulty::Hard);
        assert_eq!((h.lr, h.feature_dim), (8e-5, 100));
        assert_eq!(h.stddev_schedule, "linear(1.0,0.1,2000000)");
        let q = resolve(&["task=quadruped_run"]).unwrap();
        assert_eq!(q.replay_capacity, 100_000);
        assert_eq!(
            resolve(&["task=quadruped_walk"]).unwrap().replay_capacity,
            1_000_000
        );
    }

    #[test]
    fn user_layers_beat_overlays_and_flags_beat_sets() {
        let c = Config::resolve(&UserLayers {
            sets: vec![
                "task=walker_walk".into(),
                "batch_size=64".into(),
                "seed=3".into(),
            ],
            flags: [("seed".to_string(), Value::Integer(9))]
                .into_iter()
                .collect(),
            ..Default::default()
        })
        .unwrap();
        assert_eq!(c.batch_size, 64);
        assert_eq!(c.nstep, 1);
        assert_eq!(c.seed, 9);
        let s = resolve(&["stddev_schedule=linear(1,0.2,50)", "lr=3e-4", "v_max=100"]).unwrap();
        assert_eq!(s.stddev_schedule, "linear(1,0.2,50)");
        assert_eq!(s.lr, 3e-4);
        assert_eq!(s.v_max(), 100.0);
    }

    #[test]
    fn errors_name_the_key_and_the_fix() {
        let e = resolve(&["batch_sise=64"]).unwrap_err().to_string();
        assert!(e.contains("batch_sise"), "{e}");
        let e = resolve(&["batch_size=-1"]).unwrap_err().to_string();
        assert!(e.contains("batch_size"), "{e}");
        let e = resolve(&["nstep=0"]).unwrap_err().to_string();
        assert!(e.contains("nstep"), "{e}");
        let e = resolve(&["task=fish_swim"]).unwrap_err().to_string();
        assert!(e.contains("difficulty=easy"), "{e}");
        assert!(resolve(&["task=fish_swim", "difficulty=medium"]).is_ok());
        let e = resolve(&["stddev_schedule=cos(1)"])
            .unwrap_err()
            .to_string();
        assert!(e.contains("stddev_schedule"), "{e}");
        let e = resolve(&["obs=rgb"]).unwrap_err().to_string();
        assert!(e.contains("rgb"), "{e}");
        for bad in ["1e30", "nan", "-1", "inf", "0"] {
            let e = resolve(&[&format!("worker_timeout_seconds={bad}")])
                .unwrap_err()
                .to_string();
            assert!(
                e.contains("worker_timeout_seconds") && e.contains("at most 604800"),
                "{bad}: {e}"
            );
        }
        for bad in [
            "train_frames=-1",
            "train_frames=99999999999999999999",
            "seed=-1",
        ] {
            let e = resolve(&[bad]).unwrap_err().to_string();
            let key = bad.split('=').next().unwrap();
            assert!(
                e.contains(&format!("`{key}`")) && e.contains("from 0 to 9223372036854775807"),
                "{bad}: {e}"
            );
        }
        assert!(matches!(
            parse_set("novalue"),
            Err(ConfigError::SetSyntax(_))
        ));
    }

    #[test]
    fn resolved_toml_round_trips_with_v_max() {
        let c = resolve(&["task=cheetah_run", "critic=scalar"]).unwrap();
        let text = c.to_toml();
        assert!(text.contains("v_max = 200"), "{text}");
        let dir = std::env::temp_dir().join(format!("d3rq-config-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("config.toml");
        std::fs::write(&path, &text).unwrap();
        let back = Config::from_file(&path).unwrap();
        assert_eq!(back.critic, CriticKind::Scalar);
        assert_eq!(back.v_max(), c.v_max());
        assert_eq!(back.to_toml(), text);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn resume_overrides_apply_on_a_resolved_config() {
        let c = resolve(&[]).unwrap();
        let flags: Table = [("train_frames".to_string(), Value::Integer(2_000_000))]
            .into_iter()
            .collect();
        let d = c.with_overrides(&["device=cpu".into()], &flags).unwrap();
        assert_eq!(d.train_frames, 2_000_000);
        assert_eq!(d.device, DeviceChoice::Cpu);
    }
}
