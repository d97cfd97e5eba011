//! Exports a randomly initialised policy (the networks' orthogonal init, plus random biases and
//! LayerNorm parameters so that every parameter matters, and a scaled last layer) and writes libtorch's actions for
//! pseudo-random observations beside it, for `bench/check_onnxruntime.sh` to compare
//! onnxruntime and the d3rq runtime against.
//!
//! ```sh
//! cargo run --release -p trainer --example export_random -- \
//!     --task walker_walk --obs pixels --out /tmp/p.onnx --count 100
//! # writes /tmp/p.onnx, /tmp/p.obs (raw observations: u8 for pixels, f32 LE for states)
//! # and /tmp/p.tch.f32 (libtorch's actions, f32 LE, [count, A])
//! ```

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Parser;
use runtime::contract::{self, PolicyMetadata};
use tch::Device;
use trainer::agent::{AgentSpec, Policy};
use trainer::config::{Config, UserLayers};
use trainer::export::{export_policy, reference_actions, Observations};
use trainer::fsio::write_bytes_atomically;

#[derive(Parser)]
struct Args {
    /// DMC task (sets the action size and bounds, and the state size).
    #[arg(long, default_value = "walker_walk")]
    task: String,
    /// pixels or state.
    #[arg(long, default_value = "pixels")]
    obs: String,
    /// The ONNX file to write.
    #[arg(long)]
    out: PathBuf,
    /// Observations to write with libtorch's actions.
    #[arg(long, default_value_t = 100)]
    count: usize,
    /// Seed of the weights and observations.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

fn main() -> Result<()> {
    let args = Args::parse();
    tch::set_num_threads(1);
    let config = Config::resolve(&UserLayers {
        sets: vec![format!("task={}", args.task), format!("obs={}", args.obs)],
        ..Default::default()
    })?;
    let env = dmc::Env::new(dmc::suite::get(&args.task)?, &trainer::env::xml_dir())?;
    let bounds = env.action_spec();
    let obs = trainer::env::obs_shape_of(&config, &env);
    let (kind, shape, stack) = obs.contract_form();
    tch::manual_seed(args.seed as i64);
    let policy = Policy::new(
        AgentSpec::from_config(&config, obs, bounds.len()),
        Device::Cpu,
    );
    policy.spread_weights();
    let meta = PolicyMetadata {
        task: args.task.clone(),
        obs_kind: kind,
        obs_shape: shape,
        frame_stack: stack,
        action_repeat: config.action_repeat as u32,
        action_low: bounds.minimum.iter().map(|&v| v as f32).collect(),
        action_high: bounds.maximum.iter().map(|&v| v as f32).collect(),
        frames_trained: 0,
        last_eval_return: None,
        version: contract::PROJECT_VERSION.into(),
    };
    let report = export_policy(&policy, &meta, &args.out)?;
    eprintln!(
        "wrote {} ({} B, {} nodes; runtime {} engine vs libtorch max |diff| {:.2e})",
        report.path.display(),
        report.bytes,
        report.nodes,
        report.engine,
        report.max_abs_diff
    );

    let observations = Observations::random(&meta, args.count, args.seed + 1);
    let actions = reference_actions(&policy, &observations, args.count)?;
    let raw: Vec<u8> = match &observations {
        Observations::Pixels(v) => v.clone(),
        Observations::State(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
    };
    let obs_path = args.out.with_extension("obs");
    write_bytes_atomically(&obs_path, &raw).with_context(|| obs_path.display().to_string())?;
    let tch_path = args.out.with_extension("tch.f32");
    let bytes: Vec<u8> = actions.iter().flat_map(|x| x.to_le_bytes()).collect();
    write_bytes_atomically(&tch_path, &bytes).with_context(|| tch_path.display().to_string())?;
    Ok(())
}
