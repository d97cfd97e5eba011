//! `trainer-lab bench-acting`: what one actor step costs on each acting path, on one core, in one
//! run: the policy's forward alone (batch 1: libtorch on the learner's policy, and the runtime's
//! native engine on the exported ONNX of the same weights), and a whole exploring step with the
//! environment (physics, and for pixels rendering and frame stacking) — the actor's frames/s
//! per core. Rounds alternate the paths so both see the same machine load; medians.

use std::time::Instant;

use anyhow::{ensure, Context, Result};
use clap::Args;
use tch::Device;

use trainer::agent::{AgentSpec, Policy};
use trainer::config::{Config, UserLayers};
use trainer::env::{env_spec, make_env};
use trainer::export::PolicyVersions;
use trainer::replay::Episode;
use trainer::rng::Rng;
use trainer::train::acting::act_and_record;

/// Options of the benchmark.
#[derive(Debug, Args)]
pub struct BenchActingArgs {
    /// DMC task.
    #[arg(long, default_value = "cartpole_swingup")]
    task: String,
    /// Comma-separated observation modes.
    #[arg(long, default_value = "state,pixels")]
    obs: String,
    /// Rounds; each times `--steps` steps of each path.
    #[arg(long, default_value_t = 5, value_parser = trainer::binaries::bounded::count(1, 10_000))]
    rounds: usize,
    /// Steps per path per round.
    #[arg(long, default_value_t = 200, value_parser = trainer::binaries::bounded::count(1, 1_000_000))]
    steps: usize,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

struct Measured {
    forward_libtorch_ms: f64,
    forward_native_ms: f64,
    step_libtorch_ms: f64,
    step_native_ms: f64,
    action_repeat: usize,
}

fn measure(args: &BenchActingArgs, obs: &str) -> Result<Measured> {
    let config = Config::resolve(&UserLayers {
        file: None,
        sets: vec![format!("task={}", args.task), format!("obs={obs}")],
        flags: Default::default(),
    })?;
    let mut env = make_env(&config, false)?;
    let layout = env.obs_shape();
    let mut spec = AgentSpec::from_config(&config, layout, env.action_dim());
    // As the learner's local actor threads hold it: a CPU copy, NCHW.
    spec.channels_last = false;
    let policy = Policy::new(spec, Device::Cpu);
    policy.spread_weights();
    let onnx = PolicyVersions::new(&config, layout)?.onnx(&policy.host_weights()?, 0)?;
    let opts = runtime::LoadOptions::for_task(config.task.clone());
    let native = runtime::Policy::load_bytes(&onnx, "bench policy", &opts)?;
    ensure!(
        native.info().engine == runtime::EngineKind::Native,
        "the export did not load on the native engine"
    );
    let exploration = acting::Exploration {
        schedule: config.schedule()?,
        seed_steps: 0,
    };
    // Past the seed phase from the first step: every step runs the policy.
    let mut actor = acting::Actor::new(
        acting::env::make_env(&env_spec(&config), false)?,
        exploration,
        Rng::new(2),
    );
    actor.set_policy(native, 1)?;
    actor.reset(Some(1))?;
    env.reset(Some(1))?;
    let mut episode = Episode::new(layout, env.action_dim());
    episode.start(env.replay_obs())?;
    let mut rng = Rng::new(2);
    let (mut fl, mut fn_, mut sl, mut sn) = (vec![], vec![], vec![], vec![]);
    let mut step = 0u64;
    for _round in 0..args.rounds {
        let t = Instant::now();
        for _ in 0..args.steps {
            std::hint::black_box(policy.act_mean_host(env.observation())?);
        }
        fl.push(t.elapsed().as_secs_f64() / args.steps as f64);
        let t = Instant::now();
        for _ in 0..args.steps {
            std::hint::black_box(actor.mean()?);
        }
        fn_.push(t.elapsed().as_secs_f64() / args.steps as f64);
        let t = Instant::now();
        for _ in 0..args.steps {
            let std = exploration.schedule.value(step);
            let (_, last) = act_and_record(
                Some(&policy),
                env.as_mut(),
                &mut episode,
                step,
                0,
                std,
                &mut rng,
            )?;
            if last {
                env.reset(None)?;
                episode.start(env.replay_obs())?;
            }
        }
        sl.push(t.elapsed().as_secs_f64() / args.steps as f64);
        let t = Instant::now();
        for _ in 0..args.steps {
            if actor.step(step)?.last {
                actor.reset(None)?;
            }
        }
        sn.push(t.elapsed().as_secs_f64() / args.steps as f64);
        step += args.steps as u64;
    }
    Ok(Measured {
        forward_libtorch_ms: 1e3 * median(fl),
        forward_native_ms: 1e3 * median(fn_),
        step_libtorch_ms: 1e3 * median(sl),
        step_native_ms: 1e3 * median(sn),
        action_repeat: config.action_repeat,
    })
}

/// Runs the benchmark and prints its table.
pub fn run(args: BenchActingArgs) -> Result<()> {
    // One core per actor, as actor processes and threads run.
    tch::set_num_threads(1);
    println!(
        "| task, obs | policy forward, libtorch ms | … native engine ms | libtorch / native | actor step, libtorch ms | … native engine ms | actor frames/s per core, libtorch | … native engine | native / libtorch |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    for obs in args.obs.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        let m = measure(&args, obs).with_context(|| format!("{obs} acting"))?;
        let fps = |ms: f64| m.action_repeat as f64 * 1e3 / ms;
        println!(
            "| {} {obs} | {:.3} | {:.3} | {:.2} | {:.3} | {:.3} | {:.0} | {:.0} | {:.2} |",
            args.task,
            m.forward_libtorch_ms,
            m.forward_native_ms,
            m.forward_libtorch_ms / m.forward_native_ms,
            m.step_libtorch_ms,
            m.step_native_ms,
            fps(m.step_libtorch_ms),
            fps(m.step_native_ms),
            fps(m.step_native_ms) / fps(m.step_libtorch_ms),
        );
    }
    Ok(())
}
