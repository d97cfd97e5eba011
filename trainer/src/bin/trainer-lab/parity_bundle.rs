//! `trainer-lab parity-bundle`: a few updates of our DrQ-v2 (`--critic scalar`) learner on real pixel
//! batches, written with everything needed to replay them through DrQ-v2's own published update
//! (`trainer/bench/drqv2_parity.py`): the initial weights, each batch before augmentation, the
//! shifts and noise our update used, the exploration std, our losses, and the weights after the
//! first and the last update.
//!
//! The bundle is one `.npz` (numpy's zip of `.npy` arrays, readable without torch). Names:
//! `config.*` (scalars), `init.*`, `after_first.*`, `after_last.*` (our weight names: encoder,
//! actor, critic, target critic), and per update `u{i}.*` (1-based).

use std::path::PathBuf;

use anyhow::{ensure, Context, Result};
use clap::Args;
use tch::{Device, Tensor};

use trainer::agent::{Agent, AgentSpec, Batch};
use trainer::augment::{shift_into, Shift, SHIFTS};
use trainer::config::{Config, UserLayers};
use trainer::device;
use trainer::obs_shape::{ObsShape, FRAME_CHANNELS};
use trainer::replay::{BatchObs, HostBatch};
use trainer::rng::Rng;
use trainer::temp_file::TempPath;

use super::bench_update::parse_variant;
use super::precision_check::collect;

/// Options of the bundle.
#[derive(Debug, Args)]
pub struct ParityBundleArgs {
    /// DMC task whose pixel episodes (uniformly random actions) fill the replay.
    #[arg(long, default_value = "cartpole_swingup")]
    task: String,
    /// Episodes collected into the replay.
    #[arg(long, default_value_t = 2, value_parser = trainer::binaries::bounded::count(1, 1_000))]
    episodes: usize,
    /// Updates to record.
    #[arg(long, default_value_t = 5, value_parser = trainer::binaries::bounded::count(1, 10_000))]
    updates: usize,
    /// Batch size.
    #[arg(long, default_value_t = 256, value_parser = trainer::binaries::bounded::count(1, 4_096))]
    batch: usize,
    /// Compute variant (as bench-update names them); default: what `train` uses on this CPU.
    #[arg(long)]
    variant: Option<String>,
    /// Seed of the initial weights, the episodes, the batches, shifts and noise.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// libtorch intra-op threads (0: libtorch's default).
    #[arg(long, default_value_t = 0, value_parser = trainer::binaries::bounded::threads())]
    threads: usize,
    /// Where the bundle is written (a few hundred MB: 32 MB of pixels per update at batch 256).
    #[arg(long, default_value = "parity_bundle.npz")]
    out: PathBuf,
}

/// (channels of the stack, height, width) of pixel observations.
fn pixel_dims(layout: ObsShape) -> Result<(usize, usize, usize)> {
    match layout {
        ObsShape::Pixels {
            stack,
            height,
            width,
        } => Ok((stack * FRAME_CHANNELS, height, width)),
        ObsShape::State { .. } => anyhow::bail!("the parity bundle is for pixel observations"),
    }
}

/// The pixel stacks of `obs` with a per-sample shift drawn from `rng`, and those shifts as
/// `f32[B, 2]` (dx, dy), the form DrQ-v2's `RandomShiftsAug` draws them in.
fn shift_batch(
    obs: &[u8],
    layout: ObsShape,
    size: usize,
    rng: &mut Rng,
) -> Result<(Vec<u8>, Vec<f32>)> {
    let (channels, height, width) = pixel_dims(layout)?;
    let len = channels * height * width;
    let mut out = vec![0u8; obs.len()];
    let mut shifts = Vec::with_capacity(2 * size);
    for b in 0..size {
        let shift = Shift {
            dx: rng.below(SHIFTS as u64) as usize,
            dy: rng.below(SHIFTS as u64) as usize,
        };
        shift_into(
            &obs[b * len..(b + 1) * len],
            &mut out[b * len..(b + 1) * len],
            channels,
            height,
            width,
            shift,
        );
        shifts.extend([shift.dx as f32, shift.dy as f32]);
    }
    Ok((out, shifts))
}

fn pixels(obs: &BatchObs) -> Result<&[u8]> {
    match obs {
        BatchObs::Pixels(p) => Ok(p),
        BatchObs::State(_) => anyhow::bail!("the parity bundle is for pixel observations"),
    }
}

/// Deep copies of every weight of `agent` (not the optimiser states), prefixed.
fn weights(agent: &Agent, prefix: &str) -> Vec<(String, Tensor)> {
    agent
        .state_tensors()
        .into_iter()
        .filter(|(name, _)| !name.starts_with("opt.") && name != "agent.updates")
        .map(|(name, t)| (format!("{prefix}.{name}"), t.detach().contiguous().copy()))
        .collect()
}

fn scalar(v: f64) -> Tensor {
    Tensor::from_slice(&[v])
}

/// Runs the updates and writes the bundle.
pub fn run(args: ParityBundleArgs) -> Result<()> {
    // A signal ends it at once; the file being written goes with it.
    trainer::binaries::stop_signals::quit_on_signal("parity-bundle")?;
    ensure!(
        args.updates > 0 && args.batch > 0,
        "--updates and --batch must be positive"
    );
    // Checked before minutes of work rather than when the bundle is written.
    let dir = match args.out.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => std::path::Path::new("."),
    };
    ensure!(
        dir.is_dir(),
        "the directory of --out, {}, does not exist: create it or pick another path",
        dir.display()
    );
    let layers = UserLayers {
        sets: vec![
            format!("task={}", args.task),
            "obs=pixels".into(),
            "critic=scalar".into(),
            format!("batch_size={}", args.batch),
        ],
        ..Default::default()
    };
    let config = Config::resolve(&layers)?;
    // The variant's name before the episodes are collected.
    let variant = args.variant.as_deref().map(parse_variant).transpose()?;
    device::set_threads(args.threads);
    let (replay, layout, action_dim) = collect(&config, args.episodes, args.seed)?;
    let mut spec = AgentSpec::from_config(&config, layout, action_dim);
    if let Some(v) = variant {
        spec.precision = v.precision;
        spec.channels_last = v.channels_last;
        spec.mlp_precision = v.mlp_precision;
        spec.native_convs = v.native_convs;
    }
    tch::manual_seed(args.seed as i64);
    let mut agent = Agent::new(spec, Device::Cpu);
    let (channels, height, width) = pixel_dims(layout)?;
    let mut bundle: Vec<(String, Tensor)> = vec![
        ("config.lr".into(), scalar(spec.lr)),
        ("config.critic_tau".into(), scalar(spec.critic_tau)),
        ("config.stddev_clip".into(), scalar(spec.stddev_clip)),
        ("config.feature_dim".into(), scalar(spec.feature_dim as f64)),
        ("config.hidden_dim".into(), scalar(spec.hidden_dim as f64)),
        ("config.updates".into(), scalar(args.updates as f64)),
        (
            "config.obs_shape".into(),
            Tensor::from_slice(&[channels as f64, height as f64, width as f64]),
        ),
        ("config.action_dim".into(), scalar(action_dim as f64)),
    ];
    bundle.extend(weights(&agent, "init"));
    println!(
        "parity-bundle: {} | encoder {:?}{}{}, MLPs {:?} | {} random episodes ({} transitions), \
         batch {}, {} updates, {} threads",
        config.task,
        spec.precision,
        if spec.channels_last {
            " channels-last"
        } else {
            ""
        },
        if spec.native_convs {
            " (native conv kernels)"
        } else {
            ""
        },
        spec.mlp_precision,
        args.episodes,
        replay.len(),
        args.batch,
        args.updates,
        tch::get_num_threads()
    );
    println!("| update | std | critic loss | actor loss | Q mean | target mean |");
    println!("|---|---|---|---|---|---|");
    let schedule = config.schedule()?;
    let mut rng = Rng::new(args.seed.wrapping_mul(2).wrapping_add(1));
    let (b, a) = (args.batch as i64, action_dim as i64);
    let obs_shape = [b, channels as i64, height as i64, width as i64];
    for i in 1..=args.updates {
        let std = schedule.value(config.seed_steps() + 2 * i as u64);
        // Unshifted, so that DrQ-v2's own augmentation can be fed the shifts we draw here.
        let host = replay.sample(args.batch, false, &mut rng)?;
        let (obs, obs_shifts) = shift_batch(pixels(&host.obs)?, layout, host.size, &mut rng)?;
        let (next_obs, next_shifts) =
            shift_batch(pixels(&host.next_obs)?, layout, host.size, &mut rng)?;
        let shifted = HostBatch {
            obs: BatchObs::Pixels(obs),
            next_obs: BatchObs::Pixels(next_obs),
            ..host.clone()
        };
        let batch = Batch::from_host(&shifted, Device::Cpu, spec.channels_last)?;
        let v = agent
            .update(&batch, std)?
            .values()
            .with_context(|| format!("update {i}"))?;
        println!(
            "| {i} | {std:.4} | {:.6} | {:.6} | {:.6} | {:.6} |",
            v.critic_loss, v.actor_loss, v.q_mean, v.target_mean
        );
        let u = |field: &str| format!("u{i}.{field}");
        let f32s = |x: &[f32], shape: &[i64]| Tensor::from_slice(x).view(shape);
        bundle.extend([
            (
                u("obs"),
                Tensor::from_slice(pixels(&host.obs)?).view(obs_shape),
            ),
            (
                u("next_obs"),
                Tensor::from_slice(pixels(&host.next_obs)?).view(obs_shape),
            ),
            (u("action"), f32s(&host.action, &[b, a])),
            (u("reward"), f32s(&host.reward, &[b])),
            (u("discount"), f32s(&host.discount, &[b])),
            (u("target_noise"), f32s(&host.target_noise, &[b, a])),
            (u("actor_noise"), f32s(&host.actor_noise, &[b, a])),
            (u("obs_shift"), f32s(&obs_shifts, &[b, 2])),
            (u("next_obs_shift"), f32s(&next_shifts, &[b, 2])),
            (u("std"), scalar(std)),
            (u("critic_loss"), scalar(v.critic_loss)),
            (u("actor_loss"), scalar(v.actor_loss)),
            (u("q_mean"), scalar(v.q_mean)),
            (u("target_mean"), scalar(v.target_mean)),
        ]);
        if i == 1 {
            bundle.extend(weights(&agent, "after_first"));
        }
    }
    bundle.extend(weights(&agent, "after_last"));
    // Written beside, then renamed: a stopped run leaves no half bundle under the name, and
    // an error no temporary.
    let (partial, file) = TempPath::create_file_beside(&args.out)
        .with_context(|| format!("writing beside {}", args.out.display()))?;
    drop(file);
    Tensor::write_npz(&bundle, partial.path())
        .with_context(|| format!("writing {}", partial.path().display()))?;
    partial
        .persist(&args.out)
        .with_context(|| format!("renaming the bundle to {}", args.out.display()))?;
    println!("wrote {}", args.out.display());
    Ok(())
}
