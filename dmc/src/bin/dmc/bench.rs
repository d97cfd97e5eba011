//! `dmc bench`: physics steps/s, render frames/s and environment throughput, as a table
//! (or JSON for `bench/compare_dm_control.sh`). Each figure is the median of several
//! timed chunks, so a noisy machine moves it less.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use anyhow::Result;
use clap::Args;
use serde_json::{json, Value};

use dmc::rng::RandomState;
use dmc::{Env, Look, PixelEnv, PixelOptions, VecPixelEnv};
use mujoco::{Camera, Data, Renderer};

/// Arguments of `dmc bench`.
#[derive(Args)]
pub struct BenchArgs {
    /// Comma-separated task names or prefixes (default: every task for physics and state
    /// envs; cartpole_swingup, walker_walk, cheetah_run, reacher_easy for rendering).
    #[arg(long)]
    tasks: Option<String>,
    /// Seconds per timed chunk (more than 0, at most 3600).
    #[arg(long, default_value_t = 0.4, value_parser = chunk_seconds)]
    seconds: f64,
    /// Timed chunks per figure (the median is reported; 1 to 1000).
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u16).range(1..=1000))]
    chunks: u16,
    /// Workers for the vectorised pixel env (default: the number of cores).
    #[arg(long)]
    workers: Option<usize>,
    /// Sections to run: physics, render, state, pixels (comma-separated; default all).
    #[arg(long, default_value = "physics,render,state,pixels")]
    only: String,
    /// Print one JSON object instead of tables.
    #[arg(long)]
    json: bool,
    /// Render with OSMesa and with EGL, each in its own process (one GL backend per
    /// process), and show both in the render table.
    #[arg(long)]
    gl_both: bool,
    /// Folder of the DMC XMLs (default: the repository's xml/).
    #[arg(long)]
    xml_dir: Option<PathBuf>,
}

/// The most seconds one timed chunk may take: an hour is already far beyond what a median needs.
const MAX_CHUNK_SECONDS: f64 = 3600.0;

/// `--seconds`: a finite number of seconds in (0, [`MAX_CHUNK_SECONDS`]].
fn chunk_seconds(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v > 0.0 && v <= MAX_CHUNK_SECONDS => Ok(v),
        _ => Err(format!(
            "`{s}` is not a number of seconds above 0 and at most {MAX_CHUNK_SECONDS}"
        )),
    }
}

const RENDER_TASKS: &[&str] = &[
    "cartpole_swingup",
    "walker_walk",
    "cheetah_run",
    "reacher_easy",
];

/// Runs `op` repeatedly in `chunks` chunks of about `seconds` each and returns the
/// median rate in operations per second. `op` returns how many operations it did.
fn rate(seconds: f64, chunks: u16, mut op: impl FnMut() -> Result<u64>) -> Result<f64> {
    op()?; // warm-up
    let mut rates = Vec::with_capacity(usize::from(chunks));
    for _ in 0..chunks.max(1) {
        let start = Instant::now();
        let mut n = 0u64;
        while start.elapsed().as_secs_f64() < seconds {
            n += op()?;
        }
        rates.push(n as f64 / start.elapsed().as_secs_f64());
    }
    rates.sort_by(|a, b| a.total_cmp(b));
    Ok(rates[rates.len() / 2])
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
}

fn selected(args: &BenchArgs, default: &[&str]) -> Vec<&'static dmc::TaskDef> {
    let wanted: Vec<String> = match &args.tasks {
        Some(list) => list.split(',').map(|s| s.trim().to_string()).collect(),
        None => default.iter().map(|s| s.to_string()).collect(),
    };
    // A full task name selects that task; anything else is a prefix ("walker").
    let matches =
        |name: &str, w: &str| name == w || (dmc::suite::get(w).is_err() && name.starts_with(w));
    dmc::suite::all()
        .filter(|d| wanted.is_empty() || wanted.iter().any(|w| matches(&d.name(), w)))
        .collect()
}

/// Raw `mj_step` rate of each distinct model, with random controls.
fn physics(args: &BenchArgs, dir: &std::path::Path) -> Result<Vec<Value>> {
    let mut rows = Vec::new();
    let mut seen = Vec::new();
    for def in selected(args, &[]) {
        if seen.contains(&def.model.file) {
            continue;
        }
        seen.push(def.model.file);
        let model = Arc::new(dmc::env::load_model(def, dir)?);
        let mut data = Data::new(model.clone())?;
        let mut rng = RandomState::new(0);
        let r = rate(args.seconds, args.chunks, || {
            data.reset()?;
            for _ in 0..200 {
                for c in data.ctrl_mut() {
                    *c = 2.0 * rng.random_sample() - 1.0;
                }
                data.step()?;
            }
            Ok(200)
        })?;
        rows.push(json!({"model": def.model.file, "mj_step_per_s": r}));
    }
    Ok(rows)
}

/// Render frames/s at 84x84 for three looks, and the read-back share.
fn render(args: &BenchArgs, dir: &std::path::Path) -> Result<Vec<Value>> {
    let mut rows = Vec::new();
    for def in selected(args, RENDER_TASKS) {
        let mut env = Env::new(def, dir)?;
        env.reset(Some(0))?;
        let camera = Camera::Fixed(def.pixel_camera);
        let mut row = json!({"task": def.name()});
        for (look, name) in [
            (Look::DmControl, "default"),
            (Look::NoShadows, "no_shadows"),
            (Look::Fast, "fast"),
        ] {
            let opts = look.render_options(84);
            let mut r = Renderer::new(env.physics().model(), opts)?;
            let mut frame = vec![0u8; 84 * 84 * 3];
            let data = env.physics_mut().data_mut();
            // Time the two halves of each frame separately: drawing, and reading the
            // pixels back (which resolves the multisampled buffer).
            let (mut draw_s, mut read_s) = (Vec::new(), Vec::new());
            r.render(data, camera, &mut frame)?;
            let start = Instant::now();
            while start.elapsed().as_secs_f64() < args.seconds * args.chunks as f64 {
                let t0 = Instant::now();
                r.draw(data, camera)?;
                let t1 = Instant::now();
                r.read_into(&mut frame)?;
                draw_s.push((t1 - t0).as_secs_f64());
                read_s.push(t1.elapsed().as_secs_f64());
            }
            let (draw, read) = (median(&mut draw_s), median(&mut read_s));
            let full = 1.0 / (draw + read);
            row[format!("{name}_fps")] = json!(full);
            row[format!("{name}_readback_ms")] = json!(1000.0 * read);
            row["gl"] = json!(r.backend().to_string());
        }
        rows.push(row);
    }
    Ok(rows)
}

/// The render section once per GL backend, each in a child `dmc bench --only render --json`
/// with `D3RQ_GL` set, rows of both in one list.
fn render_each_backend(args: &BenchArgs, dir: &std::path::Path) -> Result<Vec<Value>> {
    let mut rows = Vec::new();
    for backend in [mujoco::GlChoice::OsMesa, mujoco::GlChoice::Egl] {
        let mut child = std::process::Command::new(std::env::current_exe()?);
        child
            .args(["bench", "--only", "render", "--json"])
            .args(["--seconds", &args.seconds.to_string()])
            .args(["--chunks", &args.chunks.to_string()])
            .arg("--xml-dir")
            .arg(dir)
            .env(mujoco::gl::GL_ENV, backend.name());
        if let Some(tasks) = &args.tasks {
            child.args(["--tasks", tasks]);
        }
        let out = child.output()?;
        anyhow::ensure!(
            out.status.success(),
            "the render benchmark on {backend} failed: {}",
            String::from_utf8_lossy(&out.stderr).trim()
        );
        let value: Value = serde_json::from_slice(&out.stdout)?;
        rows.extend(value["render"].as_array().cloned().unwrap_or_default());
    }
    Ok(rows)
}

/// State-env control steps/s, beside raw mj_step × n_sub for the same task.
fn state(args: &BenchArgs, dir: &std::path::Path) -> Result<Vec<Value>> {
    let mut rows = Vec::new();
    for def in selected(args, &[]) {
        let mut env = Env::new(def, dir)?;
        let mut rng = RandomState::new(1);
        env.reset(Some(0))?;
        let (lo, hi) = (
            env.action_spec().minimum.clone(),
            env.action_spec().maximum.clone(),
        );
        let mut action = vec![0.0; lo.len()];
        let r = rate(args.seconds, args.chunks, || {
            for _ in 0..50 {
                for (i, a) in action.iter_mut().enumerate() {
                    *a = lo[i] + (hi[i] - lo[i]) * rng.random_sample();
                }
                if env.step(&action)?.last() {
                    env.reset(None)?;
                }
            }
            Ok(50)
        })?;
        rows.push(json!({"task": def.name(), "n_sub": env.n_sub_steps(), "env_steps_per_s": r}));
    }
    Ok(rows)
}

/// Agent steps/s summed over the envs of `venv`.
fn vec_rate(args: &BenchArgs, mut venv: VecPixelEnv) -> Result<f64> {
    let n = venv.len();
    venv.reset(&vec![None; n])?;
    let actions = vec![0.1f32; n * venv.action_len()];
    rate(args.seconds, args.chunks, || {
        let (_, results) = venv.step(&actions)?;
        if results.iter().any(|r| r.last) {
            venv.reset(&vec![None; n])?;
        }
        Ok(n as u64)
    })
}

/// Pixel-env agent steps/s (action repeat 2 + one 84x84 frame): one env, and N envs on
/// N threads and in N worker processes (`dmc worker`).
fn pixels(args: &BenchArgs, dir: &std::path::Path) -> Result<Vec<Value>> {
    let workers = args
        .workers
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(2, |n| n.get()));
    let mut rows = Vec::new();
    for def in selected(args, RENDER_TASKS) {
        let mut row = json!({"task": def.name(), "workers": workers});
        for (look, name) in [
            (Look::DmControl, "default"),
            (Look::NoShadows, "no_shadows"),
            (Look::Fast, "fast"),
        ] {
            let opts = PixelOptions {
                look,
                ..PixelOptions::default()
            };
            let mut env = PixelEnv::new(def, dir, opts.clone())?;
            env.reset(Some(0))?;
            let action = vec![0.1f32; env.action_len()];
            let one = rate(args.seconds, args.chunks, || {
                if env.step(&action)?.last {
                    env.reset(None)?;
                }
                Ok(1)
            })?;
            drop(env);
            let threads = VecPixelEnv::new(def, dir, opts.clone(), workers)?;
            let threads = vec_rate(args, threads)?;
            let mut worker = std::process::Command::new(std::env::current_exe()?);
            worker.arg("worker");
            let procs = VecPixelEnv::spawn_processes(def, dir, opts, workers, worker)?;
            let procs = vec_rate(args, procs)?;
            row[format!("{name}_fps_1")] = json!(one);
            row[format!("{name}_fps_n_threads")] = json!(threads);
            row[format!("{name}_fps_n_procs")] = json!(procs);
            // The key before there were two backends (bench/ratio_table.py reads it).
            row[format!("{name}_fps_n")] = json!(threads);
        }
        rows.push(row);
    }
    Ok(rows)
}

fn get(v: &Value, key: &str) -> f64 {
    v[key].as_f64().unwrap_or(f64::NAN)
}

/// `dmc bench`.
pub fn bench(args: BenchArgs) -> Result<()> {
    let dir = crate::xml_dir(&args.xml_dir);
    let sections: Vec<&str> = args.only.split(',').map(str::trim).collect();
    let mut out = json!({"mujoco": mujoco::mujoco_version()});
    if sections.contains(&"physics") {
        out["physics"] = json!(physics(&args, &dir)?);
    }
    if sections.contains(&"render") {
        out["render"] = json!(if args.gl_both {
            render_each_backend(&args, &dir)?
        } else {
            render(&args, &dir)?
        });
    }
    if sections.contains(&"state") {
        out["state"] = json!(state(&args, &dir)?);
    }
    if sections.contains(&"pixels") {
        out["pixels"] = json!(pixels(&args, &dir)?);
    }
    if args.json {
        println!("{out}");
        return Ok(());
    }
    if let Some(rows) = out["physics"].as_array() {
        println!(
            "\nphysics: raw mj_step/s (random controls)\n{:28} {:>12}",
            "model", "mj_step/s"
        );
        for r in rows {
            println!(
                "{:28} {:>12.0}",
                r["model"].as_str().unwrap_or(""),
                get(r, "mj_step_per_s")
            );
        }
    }
    if let Some(rows) = out["render"].as_array() {
        println!(
            "\nrender 84x84 frames/s (read-back ms)\n{:20} {:24} {:>16} {:>16} {:>16}",
            "task", "GL", "default", "no shadows", "fast"
        );
        for r in rows {
            let cell = |k: &str| {
                format!(
                    "{:.0} ({:.2})",
                    get(r, &format!("{k}_fps")),
                    get(r, &format!("{k}_readback_ms"))
                )
            };
            println!(
                "{:20} {:24} {:>16} {:>16} {:>16}",
                r["task"].as_str().unwrap_or(""),
                r["gl"].as_str().unwrap_or(""),
                cell("default"),
                cell("no_shadows"),
                cell("fast")
            );
        }
    }
    if let Some(rows) = out["state"].as_array() {
        println!(
            "\nstate env: control steps/s\n{:28} {:>6} {:>14}",
            "task", "n_sub", "steps/s"
        );
        for r in rows {
            println!(
                "{:28} {:>6} {:>14.0}",
                r["task"].as_str().unwrap_or(""),
                r["n_sub"],
                get(r, "env_steps_per_s")
            );
        }
    }
    if let Some(rows) = out["pixels"].as_array() {
        println!("\npixel env: agent steps/s (action repeat 2 + one 84x84 frame), one env and");
        println!(
            "N envs on N threads or in N worker processes (llvmpipe rasterizes one frame at a"
        );
        println!("time per process, so only processes scale)");
        let looks = [
            ("default", "default"),
            ("no_shadows", "no shadow"),
            ("fast", "fast"),
        ];
        let (mut groups, mut columns) = (format!("{:20}", ""), format!("{:20}", "task"));
        for (_, label) in looks {
            groups += &format!(" {label:^35}");
            for col in ["x1", "xN threads", "xN procs"] {
                columns += &format!(" {col:>11}");
            }
        }
        println!("{}\n{columns}", groups.trim_end());
        for r in rows {
            let cells: Vec<String> = looks
                .iter()
                .flat_map(|(l, _)| {
                    [
                        get(r, &format!("{l}_fps_1")),
                        get(r, &format!("{l}_fps_n_threads")),
                        get(r, &format!("{l}_fps_n_procs")),
                    ]
                })
                .map(|v| format!("{v:>11.1}"))
                .collect();
            println!(
                "{:20} {}   (N = {})",
                r["task"].as_str().unwrap_or(""),
                cells.join(" "),
                r["workers"]
            );
        }
    }
    Ok(())
}
