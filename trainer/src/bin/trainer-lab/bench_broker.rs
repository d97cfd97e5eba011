//! `trainer-lab bench-broker --broker URL`: what remote actors cost on the wire and at the learner.
//! It records real episodes of a task (rendered frames for pixels, random actions), then times
//! encoding (zstd) and decoding, and pushes them through the broker as actors do (one XADD +
//! counter per episode) while a learner takes them in (XREAD, decode, checks, replay insert):
//! bytes per frame, compression ratio, episodes/s and the learner's ingest cost per episode.

use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use clap::Args;

use trainer::agent::{AgentSpec, Policy};
use trainer::broker::keys::RunKeys;
use trainer::broker::link::Link;
use trainer::broker::policy::{decode_policy, encode_policy};
use trainer::broker::send::send_episode;
use trainer::broker::wire::raw_len;
use trainer::broker::{
    decode_episode, encode_episode, run_description, EpisodeInfo, LearnerBroker, RunShape,
};
use trainer::config::{Config, UserLayers};
use trainer::env::make_env;
use trainer::export::PolicyVersions;
use trainer::replay::{Episode, Replay};
use trainer::rng::Rng;

/// Options of the benchmark.
#[derive(Debug, Args)]
pub struct BenchBrokerArgs {
    /// The broker to measure (a scratch one: the bench writes a run `bench/…` there and
    /// deletes it).
    #[arg(long, value_name = "URL")]
    broker: String,
    /// DMC task.
    #[arg(long, default_value = "cartpole_balance")]
    task: String,
    /// Comma-separated observation modes.
    #[arg(long, default_value = "pixels,state")]
    obs: String,
    /// Distinct episodes recorded per mode (each is sent `--repeat` times).
    #[arg(long, default_value_t = 4, value_parser = trainer::binaries::bounded::count(1, 10_000))]
    episodes: usize,
    /// Sends of each recorded episode through the broker.
    #[arg(long, default_value_t = 10, value_parser = trainer::binaries::bounded::count(1, 1_000_000))]
    repeat: usize,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

struct Measured {
    obs: String,
    steps: usize,
    raw_mb: f64,
    wire_mb: f64,
    encode_ms: f64,
    decode_ms: f64,
    episodes_per_s: f64,
    ingest_ms: f64,
    action_repeat: usize,
    policy_mb: f64,
}

fn record(config: &Config, n: usize) -> Result<(RunShape, Vec<Episode>)> {
    let mut env = make_env(config, false)?;
    let shape = RunShape {
        run: format!("bench/{}_{}", config.task, std::process::id()),
        task: config.task.clone(),
        layout: env.obs_shape(),
        action_dim: env.action_dim(),
    };
    let mut rng = Rng::new(1);
    let mut out = Vec::new();
    for k in 0..n {
        let mut e = Episode::new(shape.layout, shape.action_dim);
        env.reset(Some(k as u32))?;
        e.start(env.replay_obs())?;
        loop {
            let a: Vec<f32> = (0..shape.action_dim)
                .map(|_| rng.uniform_range(-1.0, 1.0) as f32)
                .collect();
            let step = env.step(&a)?;
            e.push(&a, step.reward, step.discount, env.replay_obs())?;
            if step.last {
                break;
            }
        }
        out.push(e);
    }
    Ok((shape, out))
}

fn measure(args: &BenchBrokerArgs, obs: &str) -> Result<Measured> {
    let config = Config::resolve(&UserLayers {
        file: None,
        sets: vec![format!("task={}", args.task), format!("obs={obs}")],
        flags: Default::default(),
    })?;
    let (shape, episodes) = record(&config, args.episodes.max(1))?;
    // What one policy fetch moves: the exported policy (encoder + actor) of this agent.
    let policy_mb = {
        let env = make_env(&config, false)?;
        let spec = AgentSpec::from_config(&config, env.obs_shape(), env.action_dim());
        let policy = Policy::new(spec, tch::Device::Cpu);
        let onnx =
            PolicyVersions::new(&config, env.obs_shape())?.onnx(&policy.host_weights()?, 0)?;
        encode_policy(1, &onnx).len() as f64 / 1e6
    };
    let info = |seq: u64| EpisodeInfo {
        actor: 1,
        instance: 1,
        seq,
        episode_return: 0.0,
        seconds: 0.0,
        policy_version: 0,
    };
    let mut encode = Vec::new();
    let mut decode = Vec::new();
    let mut wire = 0usize;
    for (k, e) in episodes.iter().enumerate() {
        let t = Instant::now();
        let m = encode_episode(&shape, e, info(k as u64 + 1));
        encode.push(t.elapsed().as_secs_f64());
        let t = Instant::now();
        decode_episode(&shape, &m)?;
        decode.push(t.elapsed().as_secs_f64());
        wire += m.len();
    }
    let steps = episodes[0].len();
    let raw = raw_len(shape.layout, shape.action_dim, steps);
    let wire = wire as f64 / episodes.len() as f64;

    // Through the broker: an actor's sends, a learner's reads into a replay.
    let description = run_description(&config)?;
    let mut learner = LearnerBroker::open(&args.broker, shape.clone(), description, None)?;
    let mut actor = Link::open(&args.broker, Duration::from_secs(10))?;
    let keys = RunKeys::new(&shape.run);
    let total = episodes.len() * args.repeat.max(1);
    let mut replay = Replay::new(
        shape.layout,
        shape.action_dim,
        (total * (steps + 1)).max(1000),
        config.nstep,
        config.discount as f32,
    );
    let start = Instant::now();
    let mut taken = 0usize;
    let mut ingest = 0.0f64;
    let mut seq = 0u64;
    for _ in 0..args.repeat.max(1) {
        for e in &episodes {
            seq += 1;
            // Encoded per send with a fresh counter, as an actor does.
            let m = encode_episode(&shape, e, info(seq));
            send_episode(&mut actor, &keys, 1, &m, steps as u64)?;
            let t = Instant::now();
            for got in learner.poll()? {
                replay.add_episode(&got.episode)?;
                taken += 1;
            }
            ingest += t.elapsed().as_secs_f64();
        }
    }
    while taken < total {
        std::thread::sleep(Duration::from_millis(20));
        let t = Instant::now();
        for got in learner.poll()? {
            replay.add_episode(&got.episode)?;
            taken += 1;
        }
        ingest += t.elapsed().as_secs_f64();
    }
    let wall = start.elapsed().as_secs_f64();
    actor.call("cleanup", |c| {
        redis::cmd("DEL")
            .arg(keys.episodes())
            .arg(keys.meta())
            .arg(keys.alive())
            .arg(keys.sent_steps())
            .arg(keys.next_actor())
            .arg(keys.policy())
            .arg(keys.limits())
            .query::<()>(c)
    })?;
    Ok(Measured {
        obs: obs.to_string(),
        steps,
        raw_mb: raw as f64 / 1e6,
        wire_mb: wire / 1e6,
        encode_ms: 1e3 * median(encode),
        decode_ms: 1e3 * median(decode),
        episodes_per_s: total as f64 / wall,
        ingest_ms: 1e3 * ingest / total as f64,
        action_repeat: config.action_repeat,
        policy_mb,
    })
}

/// What one policy version costs, from the learner's weights to a policy an actor acts with
/// (medians of 5), beside what the libtorch actors did before (raw weights into libtorch).
struct VersionCost {
    policy_mb: f64,
    /// Learner: host copy of the weights, the export graph with them, serialised.
    export_ms: f64,
    /// Learner: the framed ONNX into the broker (HSET).
    publish_ms: f64,
    /// Actor: version and bytes from the broker (HGET), framing and CRC checked.
    fetch_ms: f64,
    /// Actor: the ONNX's bytes loaded by the runtime (`Policy::load_bytes`; native engine,
    /// no check against tract / with it).
    compile_ms: f64,
    compile_verified_ms: f64,
    /// Before: the weights as f32 (what protocol 2 sent) and their copy into a libtorch policy.
    raw_weights_mb: f64,
    load_libtorch_ms: f64,
}

fn version_cost(args: &BenchBrokerArgs, config: &Config) -> Result<VersionCost> {
    const REPS: usize = 5;
    let env = make_env(config, false)?;
    let spec = AgentSpec::from_config(config, env.obs_shape(), env.action_dim()).exported();
    let mut policy = Policy::new(spec, tch::Device::Cpu);
    let mut versions = PolicyVersions::new(config, env.obs_shape())?;
    let timed = |f: &mut dyn FnMut() -> Result<()>| -> Result<f64> {
        let mut t = Vec::with_capacity(REPS);
        for _ in 0..REPS {
            let start = Instant::now();
            f()?;
            t.push(start.elapsed().as_secs_f64());
        }
        Ok(1e3 * median(t))
    };
    let mut onnx = Vec::new();
    let export_ms = timed(&mut || {
        onnx = versions.onnx(&policy.host_weights()?, 0)?;
        Ok(())
    })?;
    let keys = RunKeys::new(&format!("bench/version_{}", std::process::id()));
    let mut link = Link::open(&args.broker, Duration::from_secs(10))?;
    let message = encode_policy(1, &onnx);
    let publish_ms = timed(&mut || {
        let key = keys.policy();
        link.call("publishing the policy", |c| {
            redis::cmd("HSET")
                .arg(&key)
                .arg("version")
                .arg(1)
                .arg("blob")
                .arg(&message)
                .query::<()>(c)
        })?;
        Ok(())
    })?;
    let fetch_ms = timed(&mut || {
        let key = keys.policy();
        let blob: Vec<u8> = link.call("reading the policy", |c| {
            redis::cmd("HGET").arg(&key).arg("blob").query(c)
        })?;
        anyhow::ensure!(decode_policy(&blob)?.1 == onnx.as_slice());
        Ok(())
    })?;
    link.call("cleanup", |c| {
        redis::cmd("DEL").arg(keys.policy()).query::<()>(c)
    })?;
    let compile = |verify: bool| -> Result<f64> {
        timed(&mut || {
            let opts = runtime::LoadOptions {
                verify,
                ..runtime::LoadOptions::for_task(config.task.clone())
            };
            let p = runtime::Policy::load_bytes(&onnx, "policy version 1", &opts)?;
            anyhow::ensure!(
                p.info().engine == runtime::EngineKind::Native,
                "the export did not load on the native engine"
            );
            Ok(())
        })
    };
    let compile_ms = compile(false)?;
    let compile_verified_ms = compile(true)?;
    let weights = policy.host_weights()?;
    let raw_weights_mb = weights
        .tensors
        .iter()
        .map(|(_, _, v)| 4 * v.len())
        .sum::<usize>() as f64
        / 1e6;
    let load_libtorch_ms = timed(&mut || {
        policy.load_host_weights(&weights)?;
        Ok(())
    })?;
    Ok(VersionCost {
        policy_mb: message.len() as f64 / 1e6,
        export_ms,
        publish_ms,
        fetch_ms,
        compile_ms,
        compile_verified_ms,
        raw_weights_mb,
        load_libtorch_ms,
    })
}

/// Runs the benchmark and prints its tables.
pub fn run(args: BenchBrokerArgs) -> Result<()> {
    println!(
        "| task, obs | steps/episode | raw MB | on the wire MB | zstd ratio | wire bytes/step | encode ms | decode ms | episodes/s through the broker | frames/s | learner ingest ms/episode | policy MB per fetch |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    for obs in args.obs.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        let m = measure(&args, obs).with_context(|| format!("{obs} episodes"))?;
        let frames = (m.steps * m.action_repeat) as f64;
        println!(
            "| {} {} | {} | {:.2} | {:.3} | {:.1}× | {:.0} | {:.1} | {:.1} | {:.1} | {:.0} | {:.1} | {:.2} |",
            args.task,
            m.obs,
            m.steps,
            m.raw_mb,
            m.wire_mb,
            m.raw_mb / m.wire_mb,
            m.wire_mb * 1e6 / m.steps as f64,
            m.encode_ms,
            m.decode_ms,
            m.episodes_per_s,
            m.episodes_per_s * frames,
            m.ingest_ms,
            m.policy_mb,
        );
    }
    println!();
    println!(
        "| task, obs: one policy version | policy message MB | learner: export ONNX ms | learner: publish ms | actor: fetch ms | actor: compile on the runtime ms | … with the tract check (first version) ms | before: raw weights MB | before: weights into libtorch ms |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    for obs in args.obs.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        let config = Config::resolve(&UserLayers {
            file: None,
            sets: vec![format!("task={}", args.task), format!("obs={obs}")],
            flags: Default::default(),
        })?;
        let c = version_cost(&args, &config).with_context(|| format!("{obs} policy versions"))?;
        println!(
            "| {} {obs} | {:.2} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} | {:.2} | {:.1} |",
            args.task,
            c.policy_mb,
            c.export_ms,
            c.publish_ms,
            c.fetch_ms,
            c.compile_ms,
            c.compile_verified_ms,
            c.raw_weights_mb,
            c.load_libtorch_ms
        );
    }
    Ok(())
}
