//! `runtime run`: a policy driving a simulated DMC task in a fixed-rate control loop.
//!
//! Each tick: observe (pixel policies: render the camera frame, stack it with the previous
//! ones, convert to f32 for models that take floats — u8 models convert inside the graph;
//! state policies: read the state), infer, actuate (the physics of `action_repeat` control
//! steps). Ticks are due at `start + k·period` with period = control timestep × action repeat
//! (the rate the policy was trained to act at), unless `--hz` or `--fast` says otherwise. At
//! the end: episode returns, per-stage latency percentiles, wake-up jitter and deadline misses.
//! With `--watch`, a replaced model file becomes the next policy version between two ticks;
//! with `--follow`, each version a learner publishes on its broker.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use dmc::video::{GifRecorder, TaskCamera};
use dmc::{PixelEnv, PixelOptions, StateEnv};
use runtime::contract::CHANNELS_PER_FRAME;
use runtime::flags::{Hertz, Seconds};
use runtime::realtime::{self, RealtimeApplied, RealtimeOptions};
use runtime::schedule::{FixedRateScheduler, MonotonicClock, DEFAULT_SPIN};
use runtime::stats::{LatencyRecorder, LoopReport};
use runtime::{ElemType, ObsKind, Policy};
use serde::Serialize;

use super::follow::{BrokerFollow, FollowArgs};
use super::watch::FileWatch;
use super::ModelArgs;

/// Arguments of `runtime run`.
#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    model: ModelArgs,
    /// Episodes to run.
    #[arg(long, default_value_t = 1)]
    episodes: usize,
    /// Seed of the first episode (dm_control's task seed); later episodes continue it.
    #[arg(long, default_value_t = 0)]
    seed: u32,
    /// Control rate in Hz, 0.1 to 100000 (default: the task's, 1 / (control timestep ×
    /// action repeat)).
    #[arg(long, conflicts_with = "fast", value_parser = Hertz::parse)]
    hz: Option<Hertz>,
    /// Run as fast as possible instead of in real time.
    #[arg(long)]
    fast: bool,
    /// Write the first episode as a GIF (state policies: rendered after the episode from the
    /// recorded joint positions, outside the control ticks).
    #[arg(long)]
    gif: Option<PathBuf>,
    /// Print one JSON object instead of tables.
    #[arg(long)]
    json: bool,
    /// Frame look for pixel policies: dm_control (what DrQ-v2 trains on), no_shadows or fast.
    #[arg(long, default_value = "dm_control")]
    look: String,
    /// Folder of the DMC XMLs (default: the repository's xml/).
    #[arg(long)]
    xml_dir: Option<PathBuf>,
    /// GL backend for rendering: auto (a GPU's EGL device, else OSMesa), egl or osmesa
    /// (default: D3RQ_GL, else auto).
    #[arg(long, value_name = "auto|egl|osmesa")]
    gl: Option<mujoco::GlChoice>,
    /// Real-time mode for the loop's thread: SCHED_FIFO (priority --rt-priority) and all
    /// memory locked in RAM, applied after loading. Needs CAP_SYS_NICE and CAP_IPC_LOCK (or
    /// root, or rtprio/memlock limits); refused with the fix named otherwise.
    #[arg(long)]
    rt: bool,
    /// SCHED_FIFO priority for --rt (1–99).
    #[arg(long, default_value_t = 80, requires = "rt")]
    rt_priority: i32,
    /// Pin the loop's thread to this CPU (with or without --rt).
    #[arg(long)]
    cpu: Option<usize>,
    /// Threads computing each observation together (latency mode, native engine; the team
    /// takes the loop thread's --rt priority, not its --cpu). 1 = the loop's thread alone.
    #[arg(long, default_value_t = 1)]
    intra_threads: usize,
    /// Control steps per action. A d3rq file says how many it was trained with (this must
    /// match it); for a file without d3rq metadata the default is DrQ-v2's 2.
    #[arg(long)]
    action_repeat: Option<usize>,
    /// Write one CSV row per tick (episode, tick, work, inference, wake-up lateness, overrun,
    /// skipped deadlines, policy version; times in µs) for plotting a soak run.
    #[arg(long)]
    trace: Option<PathBuf>,
    /// Take the model file again whenever it is replaced (`mv new.onnx MODEL` replaces it
    /// atomically): loaded beside the loop and taken between two ticks, as versions 1, 2, …
    /// (the file as started is version 0). A replacement that cannot be loaded or has
    /// another contract is reported and the loop keeps its version.
    #[arg(long, conflicts_with = "follow")]
    watch: bool,
    /// Take each policy version the learner of a run publishes on this broker
    /// (`redis://[user:password@]host:port/db`, as `trainer train --broker` and `actor
    /// --broker` take it): loaded beside the loop and taken between two ticks, numbered as
    /// the learner numbers them. While the broker is away the loop keeps its version.
    #[arg(long, value_name = "BROKER_URL")]
    follow: Option<String>,
    /// The run to follow (default: the run started last on the broker).
    #[arg(long, value_name = "RUN_ID", requires = "follow")]
    follow_run: Option<String>,
    /// How often the published version is read, seconds.
    #[arg(long, default_value = "0.5", value_parser = Seconds::parse_positive, requires = "follow")]
    follow_every: Seconds,
}

/// The simulated task, seen the way the policy sees it.
enum Plant {
    /// Stacked frames; `floats` holds them as f32 for foreign models that take floats.
    Pixels {
        env: Box<PixelEnv>,
        floats: Option<Vec<f32>>,
    },
    State {
        env: Box<StateEnv>,
        obs: Vec<f32>,
    },
}

#[derive(Serialize)]
struct Output {
    task: String,
    model: String,
    engine: String,
    episodes: Vec<f64>,
    mean_return: f64,
    realtime: RealtimeApplied,
    intra_threads: usize,
    /// How the dense layers' weights are stored (`f32`, `bf16`).
    dense_weights: &'static str,
    /// The policy version of the first tick and of the last, and how many times it changed.
    first_version: u64,
    last_version: u64,
    versions_taken: u64,
    #[serde(flatten)]
    report: LoopReport,
}

/// Per-stage recorders.
struct Stages {
    render: LatencyRecorder,
    stack_convert: LatencyRecorder,
    infer: LatencyRecorder,
    actuate: LatencyRecorder,
    tick: LatencyRecorder,
    jitter: LatencyRecorder,
}

impl Stages {
    fn new(capacity: usize) -> Stages {
        let r = |name: &str| LatencyRecorder::with_capacity(name, capacity);
        Stages {
            render: r("render"),
            stack_convert: r("stack/convert"),
            infer: r("infer"),
            actuate: r("actuate/step"),
            tick: r("whole tick"),
            jitter: r("wake-up jitter"),
        }
    }
}

fn check_bounds(policy: &Policy, low: &[f64], high: &[f64], task: &str) -> Result<()> {
    let Some(meta) = &policy.info().metadata else {
        return Ok(());
    };
    let close = |a: &[f32], b: &[f64]| {
        a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (*x as f64 - y).abs() < 1e-6)
    };
    if !close(&meta.action_low, low) || !close(&meta.action_high, high) {
        bail!(
            "the policy's action bounds {:?}..{:?} are not {task}'s {low:?}..{high:?}: it was exported for another task",
            meta.action_low,
            meta.action_high
        );
    }
    Ok(())
}

/// `runtime run`.
pub fn run(args: Args) -> Result<()> {
    if args.episodes == 0 {
        bail!("--episodes 0: run at least 1 episode");
    }
    // Checked before the run, so a path that cannot be written does not waste the episodes.
    for (flag, path) in [("--gif", &args.gif), ("--trace", &args.trace)] {
        if let Some(path) = path {
            check_output_path(flag, path)?;
        }
    }
    if let Some(gl) = args.gl {
        mujoco::gl::init(gl)?;
    }
    let mut policy = args.model.load()?;
    let info = policy.info().clone();
    let Some(task) = info.task.clone() else {
        bail!(
            "{} has no d3rq metadata naming its task: pass --task (e.g. --task cartpole_swingup)",
            args.model.model.display()
        );
    };
    let def = dmc::suite::get(&task)?;
    let xml_dir = args
        .xml_dir
        .clone()
        .unwrap_or_else(dmc::env::default_xml_dir);
    let meta = info.metadata.as_ref();
    let action_repeat = match (meta, args.action_repeat) {
        (_, Some(0)) => bail!("--action-repeat must be at least 1"),
        (Some(m), Some(r)) if r != m.action_repeat as usize => bail!(
            "--action-repeat {r}: {} was trained with an action repeat of {}; drop the flag",
            args.model.model.display(),
            m.action_repeat
        ),
        (Some(m), _) => m.action_repeat as usize,
        (None, Some(r)) => r,
        (None, None) => {
            eprintln!(
                "note: action repeat 2 (DrQ-v2's; --action-repeat sets it for a file without d3rq metadata)"
            );
            2
        }
    };
    let look = dmc::Look::parse(&args.look).with_context(|| {
        format!(
            "unknown --look {}: use dm_control, no_shadows or fast",
            args.look
        )
    })?;

    let mut plant = match info.obs_kind {
        ObsKind::Pixels => {
            let shape = &info.input_shape;
            if super::channels_last(shape) {
                bail!(
                    "pixel policy input {shape:?} is channels last ([1, H, W, 3·stack], as JAX/Flax and TensorFlow export images); `runtime run` renders channels first ([1, 3·stack, H, W]): export the policy with channels-first input, or feed it through the Rust API or the C ABI in its own layout"
                );
            }
            if shape.len() != 4
                || !shape[1].is_multiple_of(CHANNELS_PER_FRAME)
                || shape[2] != shape[3]
            {
                bail!("pixel policy input {:?} is not [1, 3·stack, S, S]", shape);
            }
            // The frame stack the policy was trained with (its metadata, checked against the
            // input when the file was read); a file without d3rq metadata has only its input's
            // channels to go by.
            let frame_stack =
                meta.map_or(shape[1] / CHANNELS_PER_FRAME, |m| m.frame_stack as usize);
            let opts = PixelOptions {
                size: shape[2] as u32,
                frame_stack,
                action_repeat,
                look,
                camera: None,
            };
            let env = Box::new(PixelEnv::new(def, &xml_dir, opts)?);
            let floats = (info.input_type == ElemType::F32).then(|| vec![0.0; info.obs_len()]);
            Plant::Pixels { env, floats }
        }
        ObsKind::State => {
            let env = Box::new(StateEnv::new(def, &xml_dir, action_repeat)?);
            if env.observation_len() != info.obs_len() {
                bail!(
                    "{task} has {} state values, the policy takes {}",
                    env.observation_len(),
                    info.obs_len()
                );
            }
            Plant::State {
                obs: vec![0.0; env.observation_len()],
                env,
            }
        }
    };
    let (env, action_len) = match &plant {
        Plant::Pixels { env, .. } => (env.env(), env.action_len()),
        Plant::State { env, .. } => (env.env(), env.action_len()),
    };
    if action_len != info.action_dim {
        bail!(
            "{task} has {action_len} actuators, the policy outputs {}",
            info.action_dim
        );
    }
    check_bounds(
        &policy,
        &env.action_spec().minimum,
        &env.action_spec().maximum,
        &task,
    )?;
    let control_dt = env.control_timestep() * action_repeat as f64;
    let ticks_per_episode = (env.step_limit() as usize).div_ceil(action_repeat);
    let period = match (args.fast, args.hz) {
        (true, _) => Duration::ZERO,
        (_, Some(hz)) => hz.period(),
        _ => Duration::from_secs_f64(control_dt),
    };

    // The GIF: pixel policies record the frames they see; a state policy's ticks only record
    // qpos (no rendering in the loop), and the frames are rendered after the episode.
    let mut gif = args.gif.as_ref().map(|_| match &plant {
        Plant::Pixels { env, .. } => {
            let side = env.options().size;
            GifRecorder::new(side, side, control_dt)
        }
        Plant::State { .. } => GifRecorder::new(STATE_GIF_SIDE, STATE_GIF_SIDE, control_dt),
    });
    let mut qpos_log: Vec<f64> = match (&plant, &gif) {
        (Plant::State { env, .. }, Some(_)) => {
            Vec::with_capacity((ticks_per_episode + 1) * env.env().physics().model().nq())
        }
        _ => Vec::new(),
    };

    let total_ticks = ticks_per_episode
        .checked_mul(args.episodes)
        .filter(|&t| t <= MAX_TICKS)
        .with_context(|| {
            format!(
                "--episodes {}: {ticks_per_episode} ticks each is more than the {MAX_TICKS} ticks one run keeps the latencies of in memory; run fewer episodes",
                args.episodes
            )
        })?;
    let mut stages = Stages::new(total_ticks);
    // The trace file is created now, so a path that cannot be written fails before the run.
    let trace_file = match &args.trace {
        Some(path) => Some(
            std::fs::File::create(path)
                .with_context(|| format!("cannot create --trace file {}", path.display()))?,
        ),
        None => None,
    };
    let mut trace = trace_file
        .as_ref()
        .map(|_| Vec::<TraceRow>::with_capacity(total_ticks));
    let mut returns = Vec::with_capacity(args.episodes);
    let mut action = vec![0f32; action_len];
    // Before the real-time settings: the watching and following threads must not inherit
    // SCHED_FIFO.
    let _watch = if args.watch {
        Some(FileWatch::start(args.model.clone(), policy.updater()).context("--watch")?)
    } else {
        None
    };
    let _follow = match &args.follow {
        Some(url) => {
            let follow = FollowArgs {
                url: url.clone(),
                run: args.follow_run.clone(),
                every: Duration::from_secs_f64(args.follow_every.get()),
            };
            Some(
                BrokerFollow::start(follow, args.model.clone(), policy.updater())
                    .context("--follow")?,
            )
        }
        None => None,
    };
    let first_version = policy.version();
    let mut versions_taken = 0u64;
    // Last, once every buffer of the loop exists: locking memory earlier would also lock what
    // loading allocated and freed.
    let applied = realtime::apply(&RealtimeOptions {
        fifo_priority: args.rt.then_some(args.rt_priority),
        lock_memory: args.rt,
        cpu: args.cpu,
    })
    .context("--rt / --cpu")?;
    // After the real-time settings: the team's threads take the loop thread's priority.
    policy.set_intra_threads(args.intra_threads)?;
    let mut scheduler = FixedRateScheduler::new(MonotonicClock::new(), period, DEFAULT_SPIN);
    let mut last_version = first_version;
    for episode in 0..args.episodes {
        let seed = (episode == 0).then_some(args.seed);
        match &mut plant {
            Plant::Pixels { env, .. } => {
                env.reset(seed)?;
            }
            Plant::State { env, obs } => obs.copy_from_slice(env.reset(seed)?.observation),
        }
        let mut episode_return = 0.0;
        // The reset (and a GIF written after the previous episode) is not a control tick.
        scheduler.restart();
        for tick_index in 0.. {
            let tick_start = Instant::now();
            // Observe.
            match &mut plant {
                Plant::Pixels { env, floats } => {
                    let t = Instant::now();
                    env.render_frame()?;
                    let t2 = Instant::now();
                    env.stack_frame();
                    if let Some(f) = floats {
                        for (dst, &src) in f.iter_mut().zip(env.observation()) {
                            *dst = f32::from(src);
                        }
                    }
                    stages.render.record(t2 - t);
                    stages.stack_convert.record(t2.elapsed());
                    if let (Some(g), 0) = (gif.as_mut(), episode) {
                        g.push(env.newest_rgb());
                    }
                }
                Plant::State { env, .. } => {
                    if gif.is_some() && episode == 0 {
                        qpos_log.extend_from_slice(env.env().physics().data().qpos());
                    }
                }
            }
            // Infer.
            let t = Instant::now();
            let out = match &plant {
                Plant::Pixels {
                    floats: Some(f), ..
                } => policy.act(f.as_slice())?,
                Plant::Pixels { env, .. } => policy.act(env.observation())?,
                Plant::State { obs, .. } => policy.act(obs.as_slice())?,
            };
            action.copy_from_slice(out);
            let infer_time = t.elapsed();
            let version = policy.version();
            if version != last_version {
                versions_taken += 1;
                last_version = version;
            }
            stages.infer.record(infer_time);
            // Actuate: the physics of one agent step.
            let t = Instant::now();
            let (reward, last) = match &mut plant {
                Plant::Pixels { env, .. } => {
                    let (r, _, last) = env.apply_action(&action)?;
                    (r, last)
                }
                Plant::State { env, obs } => {
                    let s = env.step(&action)?;
                    let (r, last) = (s.reward, s.last);
                    obs.copy_from_slice(s.observation);
                    (r, last)
                }
            };
            stages.actuate.record(t.elapsed());
            let work = tick_start.elapsed();
            stages.tick.record(work);
            episode_return += reward;
            let tick = scheduler.wait_next();
            if !tick.overrun {
                stages.jitter.record(tick.lateness);
            }
            if let Some(rows) = trace.as_mut() {
                rows.push(TraceRow {
                    episode,
                    tick: tick_index,
                    work,
                    infer: infer_time,
                    lateness: tick.lateness,
                    overrun: tick.overrun,
                    skipped: tick.skipped,
                    version,
                });
            }
            if last {
                break;
            }
        }
        returns.push(episode_return);
        if let (Plant::State { env, .. }, Some(g), 0) = (&mut plant, gif.as_mut(), episode) {
            TaskCamera::new(env.env(), STATE_GIF_SIDE)?.render_positions(
                env.env_mut().physics_mut(),
                &qpos_log,
                g,
            )?;
        }
    }

    let mut rows: Vec<&LatencyRecorder> = Vec::new();
    for r in [
        &stages.render,
        &stages.stack_convert,
        &stages.infer,
        &stages.actuate,
        &stages.tick,
    ] {
        if !r.is_empty() {
            rows.push(r);
        }
    }
    let report = LoopReport::new(
        &rows,
        &stages.jitter,
        stages.tick.len() as u64,
        scheduler.overruns(),
        scheduler.skipped(),
        period,
    );
    let mean_return = returns.iter().sum::<f64>() / returns.len() as f64;
    if args.json {
        let out = Output {
            task,
            model: args.model.model.display().to_string(),
            engine: format!("{:?}", info.engine),
            episodes: returns,
            mean_return,
            realtime: applied,
            intra_threads: args.intra_threads,
            dense_weights: info.dense_weights.name(),
            first_version,
            last_version,
            versions_taken,
            report,
        };
        println!("{}", serde_json::to_string(&out)?);
    } else {
        println!(
            "{task}: {} episode(s) with {} ({:?} engine)",
            returns.len(),
            args.model.model.display(),
            info.engine
        );
        for (i, r) in returns.iter().enumerate() {
            println!("  episode {i}: return {r:.1}");
        }
        println!("  mean return {mean_return:.1}");
        println!("  real-time settings: {}", applied.describe());
        println!("  threads per observation: {}", args.intra_threads);
        println!("  dense weights: {}", info.dense_weights.name());
        println!(
            "  policy version: {first_version} at the first tick, {last_version} at the last ({versions_taken} taken)\n"
        );
        print!("{}", report.to_table());
    }
    // The files last: the returns and the table above are printed even if writing fails.
    if let (Some(rows), Some(file), Some(path)) = (&trace, trace_file, &args.trace) {
        write_trace(file, rows)
            .with_context(|| format!("writing --trace file {}", path.display()))?;
        if !args.json {
            println!("wrote {} ({} ticks)", path.display(), rows.len());
        }
    }
    if let (Some(g), Some(path)) = (gif, args.gif.as_ref()) {
        g.save(path)?;
        if !args.json {
            println!("wrote {} ({} frames)", path.display(), g.len());
        }
    }
    Ok(())
}

/// Refuses an output path that cannot be a file: a directory, or one whose folder is missing.
fn check_output_path(flag: &str, path: &std::path::Path) -> Result<()> {
    if path.is_dir() {
        bail!(
            "{flag} {} is a directory: give a file path (e.g. {})",
            path.display(),
            path.join(if flag == "--gif" {
                "episode.gif"
            } else {
                "ticks.csv"
            })
            .display()
        );
    }
    match path.parent().filter(|p| !p.as_os_str().is_empty()) {
        Some(dir) if !dir.is_dir() => bail!(
            "{flag} {}: the folder {} does not exist; create it first",
            path.display(),
            dir.display()
        ),
        _ => Ok(()),
    }
}

/// One tick of a `--trace` file.
struct TraceRow {
    episode: usize,
    tick: usize,
    work: Duration,
    infer: Duration,
    lateness: Duration,
    overrun: bool,
    skipped: u64,
    /// The policy version that computed the tick's action.
    version: u64,
}

/// Writes the trace as CSV, times in µs.
fn write_trace(file: std::fs::File, rows: &[TraceRow]) -> std::io::Result<()> {
    use std::io::Write;
    let us = |d: Duration| d.as_secs_f64() * 1e6;
    let mut w = std::io::BufWriter::new(file);
    writeln!(
        w,
        "episode,tick,work_us,infer_us,lateness_us,overrun,skipped,version"
    )?;
    for r in rows {
        writeln!(
            w,
            "{},{},{:.1},{:.1},{:.1},{},{},{}",
            r.episode,
            r.tick,
            us(r.work),
            us(r.infer),
            us(r.lateness),
            u8::from(r.overrun),
            r.skipped,
            r.version
        )?;
    }
    w.flush()
}

/// The most ticks one run records (every tick's stage times are kept for the percentiles:
/// ≈ 100 bytes a tick with a trace).
const MAX_TICKS: usize = 10_000_000;

/// Side of the frames of a state policy's GIF (rendered offline, so larger than the 84 px a
/// pixel policy sees; DMC models keep MuJoCo's default 640×480 offscreen buffer).
const STATE_GIF_SIDE: u32 = 240;
