//! `dmc rollout` and `dmc render`.

use std::io::{BufRead, Write};
use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::Args;
use serde_json::{json, Map, Value};

use dmc::rng::RandomState;
use dmc::video::{write_png, GifRecorder};
use dmc::Env;

/// Arguments of `dmc rollout`.
#[derive(Args)]
pub struct RolloutArgs {
    /// Task name, e.g. cartpole_swingup (see `dmc list`).
    #[arg(long)]
    task: String,
    /// Seed of the task's generator (dm_control's task_kwargs={'random': seed}).
    #[arg(long, default_value_t = 0)]
    seed: u32,
    /// Actions to apply: one JSON array of floats per line, in the task's own units.
    #[arg(long, conflicts_with = "random")]
    actions: Option<PathBuf>,
    /// Uniform random actions from RandomState(seed + 1000), as the golden traces use.
    #[arg(long)]
    random: bool,
    /// Control steps (default: every line of --actions, or 1000 with --random).
    #[arg(long)]
    steps: Option<usize>,
    /// Folder of the DMC XMLs (default: the repository's xml/).
    #[arg(long)]
    xml_dir: Option<PathBuf>,
}

/// Where the actions come from.
enum Actions {
    File(Vec<Vec<f64>>),
    Random(RandomState),
}

impl Actions {
    fn next(&mut self, i: usize, env: &Env) -> Result<Option<Vec<f64>>> {
        let spec = env.action_spec();
        Ok(match self {
            Actions::File(list) => list.get(i).cloned(),
            Actions::Random(rng) => Some(rng.uniform_each(&spec.minimum, &spec.maximum)?),
        })
    }
}

fn read_actions(path: &PathBuf) -> Result<Vec<Vec<f64>>> {
    let file = std::fs::File::open(path)
        .with_context(|| format!("cannot open actions file {}", path.display()))?;
    let mut out = Vec::new();
    for (n, line) in std::io::BufReader::new(file).lines().enumerate() {
        let line = line.with_context(|| format!("reading {}", path.display()))?;
        if line.trim().is_empty() {
            continue;
        }
        let action: Vec<f64> = serde_json::from_str(&line).with_context(|| {
            format!(
                "{} line {}: expected a JSON array of numbers, e.g. [0.1, -0.3]",
                path.display(),
                n + 1
            )
        })?;
        out.push(action);
    }
    Ok(out)
}

fn line(env: &Env, step: usize, reward: Option<f64>, discount: Option<f64>, last: bool) -> Value {
    let d = env.physics().data();
    let spec = env.observation_spec();
    let mut obs = Map::new();
    for e in &spec.entries {
        obs.insert(
            e.name.to_string(),
            json!(spec.slice(env.observation(), e.name).unwrap_or(&[])),
        );
    }
    json!({
        "step": step,
        "time": d.time(),
        "qpos": d.qpos(),
        "qvel": d.qvel(),
        "observation": obs,
        "reward": reward,
        "discount": discount,
        "last": last,
    })
}

/// `dmc rollout`.
pub fn rollout(args: RolloutArgs) -> Result<()> {
    let def = dmc::suite::get(&args.task)?;
    let mut env = Env::new(def, &crate::xml_dir(&args.xml_dir))?;
    let mut actions = match (&args.actions, args.random) {
        (Some(path), _) => Actions::File(read_actions(path)?),
        (None, true) => Actions::Random(RandomState::new(args.seed.wrapping_add(1000))),
        (None, false) => bail!("give --actions FILE or --random"),
    };
    let steps =
        match (&actions, args.steps) {
            (Actions::File(list), Some(n)) if n > list.len() => bail!(
            "--steps {n}, but {} holds {} action line(s): give --steps {} or fewer, or more lines",
            args.actions.as_ref().map_or(String::new(), |p| p.display().to_string()),
            list.len(),
            list.len()
        ),
            (_, Some(n)) => n,
            (Actions::File(list), None) => list.len(),
            _ => env.step_limit() as usize,
        };
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    env.reset(Some(args.seed))?;
    writeln!(out, "{}", line(&env, 0, None, None, false))?;
    for i in 0..steps {
        let Some(action) = actions.next(i, &env)? else {
            break;
        };
        let ts = env
            .step(&action)
            .with_context(|| format!("step {}", i + 1))?;
        let (reward, discount, last) = (ts.reward, ts.discount, ts.last());
        writeln!(out, "{}", line(&env, i + 1, reward, discount, last))?;
        if last {
            break;
        }
    }
    out.flush()?;
    Ok(())
}

/// Arguments of `dmc render`.
#[derive(Args)]
pub struct RenderArgs {
    /// Task name, e.g. cartpole_swingup.
    #[arg(long)]
    task: String,
    /// Seed of the task's generator.
    #[arg(long, default_value_t = 0)]
    seed: u32,
    /// The PNG to write (the frame after --steps steps).
    #[arg(long)]
    out: PathBuf,
    /// Random control steps before the frame (RandomState(seed + 1000) actions).
    #[arg(long, default_value_t = 0)]
    steps: usize,
    /// Also write every step's frame as a GIF.
    #[arg(long)]
    gif: Option<PathBuf>,
    /// Frame width and height in pixels.
    #[arg(long, default_value_t = 84)]
    size: u32,
    /// Camera id (default: the task's pixel camera).
    #[arg(long)]
    camera: Option<usize>,
    /// The cheap look (no shadows or multisampling) instead of dm_control's.
    #[arg(long)]
    fast: bool,
    /// Folder of the DMC XMLs (default: the repository's xml/).
    #[arg(long)]
    xml_dir: Option<PathBuf>,
}

/// `dmc render`.
pub fn render(args: RenderArgs) -> Result<()> {
    let def = dmc::suite::get(&args.task)?;
    let mut env = Env::new(def, &crate::xml_dir(&args.xml_dir))?;
    let opts = if args.fast {
        mujoco::RenderOptions::fast(args.size, args.size)
    } else {
        let (w, h) = env.physics().model().offscreen_size();
        let mut o = mujoco::RenderOptions::new(args.size, args.size);
        if args.size > w.min(h) {
            o.offscreen = Some((args.size.max(w), args.size.max(h)));
        }
        o
    };
    let mut renderer = mujoco::Renderer::new(env.physics().model(), opts)?;
    let camera = mujoco::Camera::Fixed(args.camera.unwrap_or(def.pixel_camera));
    let mut frame = vec![0u8; renderer.options().frame_len()];
    let mut gif = args
        .gif
        .as_ref()
        .map(|_| GifRecorder::new(args.size, args.size, env.control_timestep()));
    let mut actions = Actions::Random(RandomState::new(args.seed.wrapping_add(1000)));
    env.reset(Some(args.seed))?;
    let started = std::time::Instant::now();
    for i in 0..=args.steps {
        if i > 0 {
            let action = actions.next(i, &env)?.unwrap_or_default();
            if env.step(&action)?.last() {
                break;
            }
        }
        if let Some(g) = gif.as_mut() {
            renderer.render(env.physics_mut().data_mut(), camera, &mut frame)?;
            g.push(&frame);
        }
    }
    let sim_seconds = started.elapsed().as_secs_f64();
    renderer.render(env.physics_mut().data_mut(), camera, &mut frame)?;
    write_png(&args.out, args.size, args.size, &frame)?;
    println!(
        "wrote {} ({}x{}, t={:.3}s)",
        args.out.display(),
        args.size,
        args.size,
        env.physics().data().time()
    );
    if let (Some(g), Some(path)) = (gif, args.gif.as_ref()) {
        g.save(path)?;
        println!(
            "wrote {} ({} frames in {:.2}s)",
            path.display(),
            g.len(),
            sim_seconds
        );
    }
    Ok(())
}
