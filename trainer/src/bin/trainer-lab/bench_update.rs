//! `trainer-lab bench-update`: times one full D3rQ update (critic + encoder step, actor step, EMA)
//! on a fixed batch for each compute variant, and the sampler thread's batch preparation.
//! With `--pytorch PYTHON` it also drives trainer/bench/pytorch_update.py (the same update in
//! PyTorch) as a child process, alternating rounds — Rust then PyTorch for each variant — so
//! both see the same machine load, and prints medians with the ratio PyTorch / Rust (> 1: Rust
//! is faster).

use std::io::{BufRead, BufReader, Write};
use std::path::PathBuf;
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};
use std::time::Instant;
use trainer::obs_shape::ObsShape;

use anyhow::{bail, Context, Result};
use clap::Args;
use tch::{Device, Kind, Tensor};

use trainer::agent::{Agent, AgentSpec, Batch};
use trainer::config::{Config, ConvKernels, ObsMode, Precision, UserLayers};
use trainer::device;
use trainer::replay::{Episode, ObsRef, Replay};
use trainer::rng::Rng;

/// Options of the benchmark.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Batch size.
    #[arg(long, default_value_t = 256, value_parser = trainer::binaries::bounded::count(1, 65_536))]
    batch: usize,
    /// Rounds; each round times `--per-round` updates of every variant (Rust, then PyTorch).
    #[arg(long, default_value_t = 4, value_parser = trainer::binaries::bounded::count(1, 10_000))]
    rounds: usize,
    /// Timed updates per variant per round.
    #[arg(long, default_value_t = 3, value_parser = trainer::binaries::bounded::count(1, 10_000))]
    per_round: usize,
    /// Untimed updates per variant before the first round.
    #[arg(long, default_value_t = 2, value_parser = trainer::binaries::bounded::count(0, 10_000))]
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
    /// libtorch intra-op threads (0: libtorch's default); PyTorch gets the same number.
    #[arg(long, default_value_t = 0, value_parser = trainer::binaries::bounded::threads())]
    threads: usize,
    /// Comma-separated variants: encoder f32, bf16, f32-cl, bf16-cl (libtorch's convolutions;
    /// cl = channels-last), f32-native (this crate's AVX2 kernels), bf16-native (its
    /// AVX512-BF16 weight gradients), each optionally with
    /// +mlp16 (Linear layers in bf16 too). State obs: f32, f32+mlp16.
    #[arg(long, default_value = "f32,bf16,f32-cl,bf16-cl,bf16-cl+mlp16")]
    variants: String,
    /// Python with torch 2.11 (trainer/bench/setup_torch_venv.sh prints it).
    #[arg(long)]
    pytorch: Option<PathBuf>,
}

/// What a variant name asks for: encoder precision and memory format, MLP precision, and
/// whether the encoder's convolutions run on the native kernels.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Variant {
    pub precision: Precision,
    pub channels_last: bool,
    pub mlp_precision: Precision,
    pub native_convs: bool,
}

impl Variant {
    /// Sets the variant's keys in `config` (the conv kernels explicitly: `auto` would pick
    /// per CPU).
    pub fn apply(&self, config: &mut Config) {
        config.precision = self.precision;
        config.channels_last = self.channels_last;
        config.mlp_precision = self.mlp_precision;
        config.conv_kernels = if self.native_convs {
            ConvKernels::Native
        } else {
            ConvKernels::Libtorch
        };
    }
}

/// The variant of a name: f32, bf16, f32-cl, bf16-cl (libtorch; cl = channels-last),
/// f32-native (the native kernels, on a channels-last batch) or bf16-native (channels-last,
/// the native bf16 weight gradients), optionally `+mlp16`.
pub(crate) fn parse_variant(v: &str) -> Result<Variant> {
    let (encoder, mlp_precision) = match v.strip_suffix("+mlp16") {
        Some(e) => (e, Precision::Bf16),
        None => (v, Precision::F32),
    };
    let (precision, channels_last, native_convs) = match encoder {
        "f32" => (Precision::F32, false, false),
        "bf16" => (Precision::Bf16, false, false),
        "f32-cl" => (Precision::F32, true, false),
        "bf16-cl" => (Precision::Bf16, true, false),
        "f32-native" => (Precision::F32, true, true),
        "bf16-native" => (Precision::Bf16, true, true),
        other => {
            bail!(
                "unknown variant `{other}`: use f32, bf16, f32-cl, bf16-cl, f32-native or \
                 bf16-native, optionally +mlp16"
            )
        }
    };
    if native_convs {
        if let Err(e) = ConvKernels::Native.resolve(precision) {
            bail!("variant `{v}`: {e}");
        }
    }
    Ok(Variant {
        precision,
        channels_last,
        mlp_precision,
        native_convs,
    })
}

/// Whether two agents compute alike: encoder precision and layout, conv kernels, MLP precision.
fn resolves_alike(a: &AgentSpec, b: &AgentSpec) -> bool {
    (
        a.precision,
        a.channels_last,
        a.native_convs,
        a.mlp_precision,
    ) == (
        b.precision,
        b.channels_last,
        b.native_convs,
        b.mlp_precision,
    )
}

/// A batch of random pixels or states (an update's cost does not depend on the values).
fn random_batch(obs: ObsShape, b: i64, a: i64, device: Device) -> Batch {
    let opts = (Kind::Float, device);
    let shape = obs.batch_shape(b);
    let draw = || match obs {
        ObsShape::Pixels { .. } => Tensor::randint(256, shape.as_slice(), (Kind::Uint8, device)),
        ObsShape::State { .. } => Tensor::randn(shape.as_slice(), opts),
    };
    Batch {
        obs: draw(),
        next_obs: draw(),
        action: Tensor::rand([b, a], opts) * 2.0 - 1.0,
        reward: Tensor::rand([b], opts),
        discount: Tensor::full([b], 0.99f64.powi(3), opts),
        target_noise: Tensor::randn([b, a], opts),
        actor_noise: Tensor::randn([b, a], opts),
    }
}

/// A random batch as the sampler thread delivers it: NHWC already when the encoder is
/// channels-last.
pub(crate) fn bench_batch(spec: &AgentSpec, batch: usize, device: Device) -> Batch {
    let mut b = random_batch(spec.obs, batch as i64, spec.action_dim, device);
    if spec.channels_last && b.obs.dim() == 4 {
        let nhwc = |t: &Tensor| t.permute([0, 2, 3, 1]).contiguous().permute([0, 3, 1, 2]);
        b.obs = nhwc(&b.obs);
        b.next_obs = nhwc(&b.next_obs);
    }
    b
}

pub(crate) fn sync(device: Device) {
    if let Device::Cuda(_) = device {
        tch::Cuda::synchronize(0);
    }
}

/// One variant of the Rust agent with its two batches and collected timings.
struct RustCase {
    name: String,
    /// The variant the training defaults resolve to on this machine (marked in the table).
    defaults: bool,
    agent: Agent,
    batches: Vec<Batch>,
    ms: Vec<f64>,
    loss: f64,
    done: usize,
}

impl RustCase {
    fn new(name: &str, spec: AgentSpec, device: Device, batch: usize) -> Self {
        tch::manual_seed(0);
        let agent = Agent::new(spec, device);
        let batches = (0..2).map(|_| bench_batch(&spec, batch, device)).collect();
        Self {
            name: name.to_string(),
            defaults: false,
            agent,
            batches,
            ms: Vec::new(),
            loss: f64::NAN,
            done: 0,
        }
    }

    fn run(&mut self, n: usize, timed: bool, device: Device) -> Result<()> {
        for _ in 0..n {
            let batch = &self.batches[self.done % 2];
            sync(device);
            let t0 = Instant::now();
            let stats = self.agent.update(batch, 0.5)?;
            // Reading the loss synchronises, as a training loop that logs it does.
            self.loss = stats.critic_loss.f_double_value(&[])?;
            if timed {
                self.ms.push(t0.elapsed().as_secs_f64() * 1e3);
            }
            self.done += 1;
        }
        Ok(())
    }
}

/// The PyTorch child process.
struct PyTorch {
    child: Child,
    stdin: ChildStdin,
    stdout: BufReader<ChildStdout>,
    banner: String,
}

impl PyTorch {
    fn start(python: &PathBuf, args: &BenchArgs, device: Device) -> Result<Self> {
        // The checkout the command runs in first (a binary carried to another machine, as
        // scripts/gpu-check does), then the one it was built from.
        let relative = PathBuf::from("trainer/bench/pytorch_update.py");
        let script = if relative.is_file() {
            relative
        } else {
            PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("bench/pytorch_update.py")
        };
        let dev = if matches!(device, Device::Cuda(_)) {
            "cuda"
        } else {
            "cpu"
        };
        let mut child = Command::new(python)
            .arg(&script)
            .args(["--batch", &args.batch.to_string()])
            .args([
                "--obs",
                &args.obs,
                "--critic",
                &args.critic,
                "--device",
                dev,
            ])
            .args(["--threads", &tch::get_num_threads().to_string()])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .spawn()
            .with_context(|| format!("starting {} {}", python.display(), script.display()))?;
        let stdin = child.stdin.take().context("PyTorch bench stdin")?;
        let mut stdout = BufReader::new(child.stdout.take().context("PyTorch bench stdout")?);
        let mut banner = String::new();
        stdout.read_line(&mut banner)?;
        let Some(banner) = banner.trim().strip_prefix("READY ").map(str::to_string) else {
            bail!("the PyTorch bench did not start (see its error above)");
        };
        Ok(Self {
            child,
            stdin,
            stdout,
            banner,
        })
    }

    /// Runs `n` updates of `variant`; returns their milliseconds and the last critic loss.
    fn run(&mut self, variant: &str, n: usize) -> Result<(Vec<f64>, f64)> {
        writeln!(self.stdin, "{variant} {n}")?;
        self.stdin.flush()?;
        let mut line = String::new();
        loop {
            line.clear();
            if self.stdout.read_line(&mut line)? == 0 {
                bail!("the PyTorch bench exited early (see its error above)");
            }
            if let Some(json) = line.trim().strip_prefix("RESULT ") {
                let v: serde_json::Value = serde_json::from_str(json)?;
                let ms = v["ms"]
                    .as_array()
                    .map(|a| a.iter().filter_map(|x| x.as_f64()).collect())
                    .unwrap_or_default();
                return Ok((ms, v["final_loss"].as_f64().unwrap_or(f64::NAN)));
            }
        }
    }
}

impl Drop for PyTorch {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Median and the 10th / 90th percentiles.
pub(crate) fn stats(ms: &[f64]) -> (f64, f64, f64) {
    let mut v = ms.to_vec();
    v.sort_by(|a, b| a.total_cmp(b));
    if v.is_empty() {
        return (f64::NAN, f64::NAN, f64::NAN);
    }
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    (at(0.5), at(0.1), at(0.9))
}

/// Times the sampler thread's work for one batch: draw, rebuild stacks, shift, make tensors.
fn time_sampling(
    config: &Config,
    obs: ObsShape,
    action_dim: usize,
    args: &BenchArgs,
    device: Device,
) -> Result<Vec<f64>> {
    let layout = obs;
    let mut replay = Replay::new(
        layout,
        action_dim,
        20_000,
        config.nstep,
        config.discount as f32,
    );
    let mut rng = Rng::new(1);
    let mut episode = Episode::new(layout, action_dim);
    let len = layout.frame_len();
    let action = vec![0.1f32; action_dim];
    for _ in 0..38 {
        for k in 0..=500 {
            let frame: Vec<u8> = (0..len).map(|_| rng.below(256) as u8).collect();
            let state: Vec<f32> = (0..len).map(|_| rng.normal() as f32).collect();
            let obs = match layout {
                ObsShape::Pixels { .. } => ObsRef::Frame(&frame),
                ObsShape::State { .. } => ObsRef::State(&state),
            };
            if k == 0 {
                episode.start(obs)?;
            } else {
                episode.push(&action, 1.0, 1.0, obs)?;
            }
        }
        replay.add_episode(&episode)?;
    }
    let mut ms = Vec::new();
    for i in 0..args.warmup + args.rounds * args.per_round {
        let t0 = Instant::now();
        let host = replay.sample(args.batch, true, &mut rng)?;
        let batch = Batch::from_host(&host, device, config.channels_last)?;
        sync(device);
        drop(batch);
        if i >= args.warmup {
            ms.push(t0.elapsed().as_secs_f64() * 1e3);
        }
    }
    Ok(ms)
}

pub(crate) fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "?".into())
}

/// Runs the benchmark and prints the table.
pub fn run(args: BenchArgs) -> Result<()> {
    let layers = UserLayers {
        sets: vec![
            format!("obs={}", args.obs),
            format!("critic={}", args.critic),
            format!("batch_size={}", args.batch),
            format!("device={}", args.device),
        ],
        ..Default::default()
    };
    let config = Config::resolve(&layers)?;
    device::set_threads(args.threads);
    let device = device::select_device(config.device)?;
    // cartpole's shapes: one action; 5 state values.
    let action_dim = 1usize;
    let obs = match config.obs {
        ObsMode::Pixels => ObsShape::Pixels {
            stack: 3,
            height: 84,
            width: 84,
        },
        ObsMode::State => ObsShape::State { dim: 5 },
    };
    let defaults = AgentSpec::from_config(&config, obs, action_dim);
    let mut cases = Vec::new();
    for v in args
        .variants
        .split(',')
        .map(str::trim)
        .filter(|v| !v.is_empty())
    {
        let variant = parse_variant(v)?;
        if config.obs == ObsMode::State
            && (variant.precision != Precision::F32 || variant.channels_last)
        {
            continue; // no encoder: only the MLP precision applies
        }
        let mut c = config.clone();
        variant.apply(&mut c);
        let spec = AgentSpec::from_config(&c, obs, action_dim);
        let mut case = RustCase::new(v, spec, device, args.batch);
        case.defaults = resolves_alike(&spec, &defaults);
        cases.push(case);
    }
    let mut torch = match &args.pytorch {
        Some(python) => Some(PyTorch::start(python, &args, device)?),
        None => None,
    };
    println!(
        "bench-update: batch {}, {} obs, {} critic, cartpole shapes, {}; {} rounds × {} updates per variant after {} warm-up; load average before {}",
        args.batch,
        args.obs,
        args.critic,
        device::describe(device),
        args.rounds,
        args.per_round,
        args.warmup,
        load_average()
    );
    if let Some(t) = &torch {
        println!("PyTorch: {}", t.banner);
    }
    // PyTorch runs each variant twice: the identical learner work (augmentation already in
    // the batch, as the Rust sampler thread delivers it) and DrQ-v2's learner, which pads and
    // grid-samples both observation batches inside the update.
    let pixels = config.obs == ObsMode::Pixels;
    let mut torch_ms: Vec<Vec<f64>> = vec![Vec::new(); cases.len()];
    let mut torch_aug_ms: Vec<Vec<f64>> = vec![Vec::new(); cases.len()];
    let mut torch_loss = vec![f64::NAN; cases.len()];
    for case in cases.iter_mut() {
        case.run(args.warmup, false, device)?;
        if let Some(t) = &mut torch {
            t.run(&case.name, args.warmup)?;
            if pixels {
                t.run(&format!("{}@aug", case.name), args.warmup)?;
            }
        }
    }
    for round in 0..args.rounds {
        for (i, case) in cases.iter_mut().enumerate() {
            case.run(args.per_round, true, device)?;
            if let Some(t) = &mut torch {
                let (ms, loss) = t.run(&case.name, args.per_round)?;
                torch_ms[i].extend(ms);
                torch_loss[i] = loss;
                if pixels {
                    let (ms, _) = t.run(&format!("{}@aug", case.name), args.per_round)?;
                    torch_aug_ms[i].extend(ms);
                }
            }
        }
        eprintln!(
            "round {}/{} done (load average {})",
            round + 1,
            args.rounds,
            load_average()
        );
    }
    let sampling = stats(&time_sampling(&config, obs, action_dim, &args, device)?);
    println!("load average after {}", load_average());
    println!();
    println!("| variant | Rust (tch) ms: median [p10, p90] | speed-up vs Rust f32 | PyTorch, same learner work: ms | PyTorch / Rust | PyTorch + DrQ-v2's in-update aug: ms | that / Rust | critic loss after (Rust, PyTorch) |");
    println!("|---|---|---|---|---|---|---|---|");
    let base = cases.first().map(|c| stats(&c.ms).0).unwrap_or(f64::NAN);
    for (i, case) in cases.iter().enumerate() {
        let (m, lo, hi) = stats(&case.ms);
        let cells = |ms: &[f64]| {
            if ms.is_empty() {
                return ("—".to_string(), "—".to_string());
            }
            let (tm, tlo, thi) = stats(ms);
            (
                format!("{tm:.0} [{tlo:.0}, {thi:.0}]"),
                format!("{:.2}×", tm / m),
            )
        };
        let (tcell, ratio) = cells(&torch_ms[i]);
        let (acell, aratio) = cells(&torch_aug_ms[i]);
        println!(
            "| {} | {m:.0} [{lo:.0}, {hi:.0}] | {:.2}× | {tcell} | {ratio} | {acell} | {aratio} | {:.4}, {:.4} |",
            if case.defaults {
                format!("{} (the defaults here)", case.name)
            } else {
                case.name.clone()
            },
            base / m,
            case.loss,
            torch_loss[i]
        );
    }
    println!(
        "| sampler thread: sample + stack + shift + tensors, batch {} | {:.1} [{:.1}, {:.1}] | | | | | | |",
        args.batch, sampling.0, sampling.1, sampling.2
    );
    Ok(())
}
