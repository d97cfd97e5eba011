//! `trainer bench-update`: times one full D3rQ update (critic + encoder step, actor step, EMA)
//! on a fixed batch for each compute variant, times the sampler thread's batch preparation, and
//! optionally runs the same update written in PyTorch (trainer/bench/pytorch_update.py) in the
//! same invocation, printing medians and the ratio PyTorch / Rust (> 1: Rust is faster).

use std::path::PathBuf;
use std::process::Command;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clap::Args;
use tch::{Device, Kind, Tensor};

use trainer::agent::{Agent, AgentSpec, Batch, ObsShape};
use trainer::config::{Config, ObsMode, Precision, UserLayers};
use trainer::device;
use trainer::replay::{Episode, ObsLayout, ObsRef, Replay};
use trainer::rng::Rng;

/// Options of the benchmark.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Batch size.
    #[arg(long, default_value_t = 256)]
    batch: usize,
    /// Timed updates per variant (the median is reported).
    #[arg(long, default_value_t = 15)]
    iters: usize,
    /// Untimed updates first.
    #[arg(long, default_value_t = 3)]
    warmup: usize,
    /// Observation mode.
    #[arg(long, default_value = "pixels", value_parser = ["pixels", "state"])]
    obs: String,
    /// Critic kind.
    #[arg(long, default_value = "distributional", value_parser = ["distributional", "scalar"])]
    critic: String,
    /// Compute device.
    #[arg(long, default_value = "auto", value_parser = ["cpu", "cuda", "auto"])]
    device: String,
    /// libtorch intra-op threads (0: libtorch's default).
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Comma-separated variants: f32, bf16, f32-cl, bf16-cl (cl = channels-last).
    #[arg(long, default_value = "f32,bf16,f32-cl,bf16-cl")]
    variants: String,
    /// Python with torch 2.11 (trainer/bench/setup_torch_venv.sh prints it) to run the
    /// PyTorch version in the same invocation.
    #[arg(long)]
    pytorch: Option<PathBuf>,
}

#[derive(Debug, Clone)]
struct Timing {
    name: String,
    median_ms: f64,
    p10_ms: f64,
    p90_ms: f64,
    /// Critic loss after the timed updates (the same batches and init for every Rust variant).
    final_loss: f64,
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    let i = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[i]
}

fn summarise(name: String, mut ms: Vec<f64>, final_loss: f64) -> Timing {
    ms.sort_by(|a, b| a.total_cmp(b));
    Timing {
        name,
        median_ms: percentile(&ms, 0.5),
        p10_ms: percentile(&ms, 0.1),
        p90_ms: percentile(&ms, 0.9),
        final_loss,
    }
}

fn parse_variant(v: &str) -> Result<(Precision, bool)> {
    Ok(match v {
        "f32" => (Precision::F32, false),
        "bf16" => (Precision::Bf16, false),
        "f32-cl" => (Precision::F32, true),
        "bf16-cl" => (Precision::Bf16, true),
        other => bail!("unknown variant `{other}`: use f32, bf16, f32-cl or bf16-cl"),
    })
}

/// A batch of random pixels or states (the update's cost does not depend on the values).
fn random_batch(obs: ObsShape, b: i64, a: i64, device: Device) -> Batch {
    let opts = (Kind::Float, device);
    let shape = obs.batch_shape(b);
    let (o, n) = match obs {
        ObsShape::Pixels { .. } => (
            Tensor::randint(256, shape.as_slice(), (Kind::Uint8, device)),
            Tensor::randint(256, shape.as_slice(), (Kind::Uint8, device)),
        ),
        ObsShape::State { .. } => (
            Tensor::randn(shape.as_slice(), opts),
            Tensor::randn(shape.as_slice(), opts),
        ),
    };
    Batch {
        obs: o,
        next_obs: n,
        action: Tensor::rand([b, a], opts) * 2.0 - 1.0,
        reward: Tensor::rand([b], opts),
        discount: Tensor::full([b], 0.99f64.powi(3), opts),
        target_noise: Tensor::randn([b, a], opts),
        actor_noise: Tensor::randn([b, a], opts),
    }
}

fn sync(device: Device) {
    if let Device::Cuda(_) = device {
        tch::Cuda::synchronize(0);
    }
}

fn time_updates(spec: AgentSpec, device: Device, args: &BenchArgs, name: String) -> Result<Timing> {
    tch::manual_seed(0);
    let mut agent = Agent::new(spec, device);
    let batches: Vec<Batch> = (0..2)
        .map(|_| random_batch(spec.obs, args.batch as i64, spec.action_dim, device))
        .collect();
    let mut ms = Vec::with_capacity(args.iters);
    let mut loss = f64::NAN;
    for i in 0..args.warmup + args.iters {
        let batch = &batches[i % batches.len()];
        sync(device);
        let t0 = Instant::now();
        let stats = agent.update(batch, 0.5)?;
        // Reading the loss synchronises, as a training loop that logs it would.
        loss = stats.critic_loss.f_double_value(&[])?;
        if i >= args.warmup {
            ms.push(t0.elapsed().as_secs_f64() * 1e3);
        }
    }
    Ok(summarise(name, ms, loss))
}

/// Times the sampler thread's work for one batch: draw, rebuild stacks, shift, make tensors.
fn time_sampling(
    config: &Config,
    obs: ObsShape,
    action_dim: usize,
    args: &BenchArgs,
    device: Device,
) -> Result<Timing> {
    let layout = match obs {
        ObsShape::Pixels { height, width, .. } => ObsLayout::Pixels {
            stack: config.frame_stack,
            height: height as usize,
            width: width as usize,
        },
        ObsShape::State { dim } => ObsLayout::State { dim: dim as usize },
    };
    let mut replay = Replay::new(
        layout,
        action_dim,
        20_000,
        config.nstep,
        config.discount as f32,
    );
    let mut rng = Rng::new(1);
    let mut episode = Episode::new(layout, action_dim);
    let frame_len = layout.frame_len();
    let mut frame = vec![0u8; frame_len];
    let mut state = vec![0f32; frame_len];
    let obs_ref = |rng: &mut Rng, frame: &mut Vec<u8>, state: &mut Vec<f32>| {
        for v in frame.iter_mut() {
            *v = rng.below(256) as u8;
        }
        for v in state.iter_mut() {
            *v = rng.normal() as f32;
        }
    };
    for _ in 0..38 {
        obs_ref(&mut rng, &mut frame, &mut state);
        let first = if matches!(layout, ObsLayout::Pixels { .. }) {
            ObsRef::Frame(&frame)
        } else {
            ObsRef::State(&state)
        };
        episode.start(first)?;
        for _ in 0..500 {
            obs_ref(&mut rng, &mut frame, &mut state);
            let next = if matches!(layout, ObsLayout::Pixels { .. }) {
                ObsRef::Frame(&frame)
            } else {
                ObsRef::State(&state)
            };
            episode.push(&vec![0.1; action_dim], 1.0, 1.0, next)?;
        }
        replay.add_episode(&episode)?;
    }
    let mut ms = Vec::new();
    for i in 0..args.warmup + args.iters {
        let t0 = Instant::now();
        let host = replay.sample(args.batch, true, &mut rng)?;
        let batch = Batch::from_host(&host, device)?;
        sync(device);
        drop(batch);
        if i >= args.warmup {
            ms.push(t0.elapsed().as_secs_f64() * 1e3);
        }
    }
    Ok(summarise(
        "sample + stack + shift + tensors (sampler thread)".into(),
        ms,
        f64::NAN,
    ))
}

fn run_pytorch(python: &PathBuf, args: &BenchArgs, device: Device) -> Result<Vec<Timing>> {
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("bench/pytorch_update.py");
    let dev = match device {
        Device::Cuda(_) => "cuda",
        _ => "cpu",
    };
    let output = Command::new(python)
        .arg(&script)
        .args(["--batch", &args.batch.to_string()])
        .args(["--iters", &args.iters.to_string()])
        .args(["--warmup", &args.warmup.to_string()])
        .args([
            "--obs",
            &args.obs,
            "--critic",
            &args.critic,
            "--device",
            dev,
        ])
        .args(["--threads", &tch::get_num_threads().to_string()])
        .args(["--variants", &args.variants])
        .output()
        .with_context(|| format!("running {} {}", python.display(), script.display()))?;
    if !output.status.success() {
        bail!(
            "the PyTorch bench failed ({}):\n{}",
            output.status,
            String::from_utf8_lossy(&output.stderr)
        );
    }
    let mut out = Vec::new();
    for line in String::from_utf8_lossy(&output.stdout).lines() {
        let Some(json) = line.strip_prefix("RESULT ") else {
            continue;
        };
        let v: serde_json::Value =
            serde_json::from_str(json).context("parsing the PyTorch bench output")?;
        let get = |k: &str| v[k].as_f64().unwrap_or(f64::NAN);
        out.push(Timing {
            name: v["variant"].as_str().unwrap_or("?").to_string(),
            median_ms: get("median_ms"),
            p10_ms: get("p10_ms"),
            p90_ms: get("p90_ms"),
            final_loss: get("final_loss"),
        });
    }
    Ok(out)
}

fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "?".into())
}

/// Runs the benchmark and prints the table.
pub fn run(args: BenchArgs) -> Result<()> {
    let mut layers = UserLayers::default();
    layers.sets = vec![
        format!("obs={}", args.obs),
        format!("critic={}", args.critic),
        format!("batch_size={}", args.batch),
        format!("device={}", args.device),
    ];
    let config = Config::resolve(&layers)?;
    device::set_threads(args.threads);
    let device = device::select_device(config.device)?;
    let (obs, action_dim) = match config.obs {
        ObsMode::Pixels => (
            ObsShape::Pixels {
                channels: 9,
                height: 84,
                width: 84,
            },
            1usize,
        ),
        ObsMode::State => (ObsShape::State { dim: 5 }, 1usize),
    };
    println!(
        "bench-update: batch {}, {} obs, {} critic, cartpole shapes (A = {action_dim}), {}, {} timed updates after {} warm-up; load average {}",
        args.batch,
        args.obs,
        args.critic,
        device::describe(device),
        args.iters,
        args.warmup,
        load_average()
    );
    let mut rust = Vec::new();
    for v in args
        .variants
        .split(',')
        .map(str::trim)
        .filter(|v| !v.is_empty())
    {
        let (precision, channels_last) = parse_variant(v)?;
        if config.obs == ObsMode::State && v != "f32" {
            continue; // no encoder: the variants do not apply
        }
        let mut c = config.clone();
        c.precision = precision;
        c.channels_last = channels_last;
        let spec = AgentSpec::from_config(&c, obs, action_dim);
        rust.push(time_updates(spec, device, &args, v.to_string())?);
    }
    let sampling = time_sampling(&config, obs, action_dim, &args, device)?;
    let torch = match &args.pytorch {
        Some(python) => run_pytorch(python, &args, device)?,
        None => Vec::new(),
    };
    println!();
    println!("| variant | Rust (tch) median ms [p10, p90] | PyTorch median ms [p10, p90] | PyTorch / Rust | critic loss after, Rust / PyTorch |");
    println!("|---|---|---|---|---|");
    let f32_ms = rust.first().map(|t| t.median_ms).unwrap_or(f64::NAN);
    for r in &rust {
        let t = torch.iter().find(|t| t.name == r.name);
        let (tcell, ratio, tloss) = match t {
            Some(t) => (
                format!("{:.1} [{:.1}, {:.1}]", t.median_ms, t.p10_ms, t.p90_ms),
                format!("{:.2}×", t.median_ms / r.median_ms),
                format!("{:.4}", t.final_loss),
            ),
            None => ("—".into(), "—".into(), "—".into()),
        };
        println!(
            "| {} | {:.1} [{:.1}, {:.1}] ({:.2}× f32) | {} | {} | {:.4} / {} |",
            r.name,
            r.median_ms,
            r.p10_ms,
            r.p90_ms,
            f32_ms / r.median_ms,
            tcell,
            ratio,
            r.final_loss,
            tloss
        );
    }
    println!(
        "| {} | {:.1} [{:.1}, {:.1}] | | | |",
        sampling.name, sampling.median_ms, sampling.p10_ms, sampling.p90_ms
    );
    Ok(())
}
