//! The `runtime` subcommands.

pub mod bench;
#[cfg(feature = "sim")]
pub mod follow;
pub mod infer;
pub mod profile;
#[cfg(feature = "sim")]
pub mod run;
#[cfg(feature = "sim")]
pub mod watch;

use anyhow::Context;
use clap::{Args as ClapArgs, ValueEnum};
use runtime::{EngineChoice, LoadOptions, ObsKind, Policy, PolicyInfo, WeightPrecision};
use std::path::PathBuf;

/// How to load the model (shared by every subcommand).
#[derive(ClapArgs, Debug, Clone)]
pub struct ModelArgs {
    /// The ONNX policy file.
    #[arg(long)]
    pub model: PathBuf,
    /// Task the policy must be for (required knowledge for files without d3rq metadata).
    #[arg(long)]
    pub task: Option<String>,
    /// Observation kind, for files without d3rq metadata (default: guessed from the input rank).
    #[arg(long, value_enum)]
    pub obs_kind: Option<ObsKindArg>,
    /// Inference engine.
    #[arg(long, value_enum, default_value_t = EngineArg::Auto)]
    pub engine: EngineArg,
    /// Skip the load-time cross-check of the native engine against tract.
    #[arg(long)]
    pub no_verify: bool,
    /// How the native engine stores dense-layer weights: f32 (exact) or bf16 (half the
    /// bytes per call, f32 arithmetic; approximate, opt-in: see the README's "bf16 dense
    /// weights").
    #[arg(long, value_enum, default_value_t = DenseWeightsArg::F32)]
    pub dense_weights: DenseWeightsArg,
}

/// Whether a pixel input `[N, A, B, C]` reads as channels last (`[N, H, W, 3·k]`, as JAX/Flax
/// and TensorFlow export images) rather than channels first (`[N, 3·k, H, W]`).
pub fn channels_last(shape: &[usize]) -> bool {
    // Square frames: [N, S, S, 3·k] with 3·k ≠ S (a channels-first [N, 3·k, S, S] has
    // shape[1] ≠ shape[2]).
    shape.len() == 4 && shape[1] == shape[2] && shape[3].is_multiple_of(3) && shape[2] != shape[3]
}

/// `--dense-weights`.
#[derive(ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum DenseWeightsArg {
    /// f32, exact.
    F32,
    /// bfloat16 weights, f32 arithmetic.
    Bf16,
}

/// `--obs-kind`.
#[derive(ValueEnum, Debug, Clone, Copy)]
pub enum ObsKindArg {
    /// Stacked camera frames.
    Pixels,
    /// State vector.
    State,
}

/// `--engine`.
#[derive(ValueEnum, Debug, Clone, Copy, PartialEq, Eq)]
pub enum EngineArg {
    /// Native when it covers the graph, else tract.
    Auto,
    /// The native engine only.
    Native,
    /// tract-onnx's optimised plan.
    Tract,
}

impl ModelArgs {
    /// Loads the policy for one observation per call.
    pub fn load(&self) -> anyhow::Result<Policy> {
        self.load_batched(1)
    }

    /// Loads `bytes` (an ONNX file named `name` in messages, a published policy version) with
    /// these options, for one observation per call.
    #[cfg(feature = "sim")]
    pub fn load_bytes(&self, bytes: &[u8], name: &str) -> anyhow::Result<Policy> {
        Policy::load_bytes(bytes, name, &self.options(1)).with_context(|| format!("loading {name}"))
    }

    /// Loads the policy for `batch` observations per call (a graph with a symbolic batch).
    pub fn load_batched(&self, batch: usize) -> anyhow::Result<Policy> {
        let policy = Policy::load_with(&self.model, &self.options(batch))
            .with_context(|| format!("loading {}", self.model.display()))?;
        if let Some(why) = &policy.info().native_unavailable {
            if self.engine == EngineArg::Auto {
                eprintln!(
                    "note: running on tract (the native engine does not cover this graph: {why})"
                );
            }
        }
        if let Some(why) = &policy.info().tract_unoptimised {
            eprintln!("note: {why}");
        }
        if let Some(note) = self.foreign_note(policy.info()) {
            eprintln!("{note}");
        }
        Ok(policy)
    }

    /// The load options these flags set, for `batch` observations per call.
    fn options(&self, batch: usize) -> LoadOptions {
        LoadOptions {
            task: self.task.clone(),
            obs_kind: self.obs_kind.map(|k| match k {
                ObsKindArg::Pixels => ObsKind::Pixels,
                ObsKindArg::State => ObsKind::State,
            }),
            engine: match self.engine {
                EngineArg::Auto => EngineChoice::Auto,
                EngineArg::Native => EngineChoice::Native,
                EngineArg::Tract => EngineChoice::Tract,
            },
            verify: !self.no_verify && self.engine != EngineArg::Tract,
            dense_weights: match self.dense_weights {
                DenseWeightsArg::F32 => WeightPrecision::F32,
                DenseWeightsArg::Bf16 => WeightPrecision::Bf16,
            },
            batch,
        }
    }

    /// For a file without d3rq metadata: what the runtime assumed in its place, and the flag
    /// that sets each. `None` for a d3rq file (its metadata says all of it).
    pub fn foreign_note(&self, info: &PolicyInfo) -> Option<String> {
        if info.metadata.is_some() {
            return None;
        }
        let shape = &info.input_shape;
        let task = match &info.task {
            Some(t) => format!("task `{t}` (from --task)"),
            None => "no task (--task names it; `runtime run` needs one)".to_string(),
        };
        let kind_from = if self.obs_kind.is_some() {
            "from --obs-kind".to_string()
        } else {
            format!("from the rank-{} input; --obs-kind sets it", shape.len())
        };
        let observations = match info.obs_kind {
            ObsKind::Pixels if channels_last(shape) => format!(
                "pixel observations ({kind_from}), channels last: {} stacked {}×{} RGB frames (the input's last dimension of {} / 3; `runtime run` renders channels first, [3·k, H, W], and cannot drive this file: feed it through the Rust API or the C ABI)",
                shape[3] / 3,
                shape[1],
                shape[2],
                shape[3]
            ),
            ObsKind::Pixels if shape.len() == 4 && shape[1].is_multiple_of(3) => format!(
                "pixel observations ({kind_from}): {} stacked {}×{} RGB frames (the input's {} channels / 3)",
                shape[1] / 3,
                shape[2],
                shape[3],
                shape[1]
            ),
            ObsKind::Pixels => format!("pixel observations ({kind_from})"),
            ObsKind::State => format!(
                "state observations ({kind_from}) of {} values",
                shape.get(1).copied().unwrap_or(0)
            ),
        };
        let batch = match info.batch_symbol.as_deref() {
            Some("") => format!("its unnamed batch dimension bound to {}", info.batch),
            Some(sym) => format!("its symbolic batch `{sym}` bound to {}", info.batch),
            None => format!("its fixed batch of {}", info.batch),
        };
        Some(format!(
            "note: {} has no d3rq metadata; assumed: {task}; {observations}; {batch}; {} actions \
             sent to the task as the graph outputs them, with no rescaling (d3rq policies \
             output the task's action bounds, [-1, 1] on DMC; MuJoCo clamps each to its \
             actuator's range). `trainer export` writes the metadata that makes this exact.",
            self.model.display(),
            info.action_dim
        ))
    }
}
