//! Bench helper for `runtime/bench/swap_soak.sh` (`SOURCE=follow`): stands in for a learner on
//! a broker and publishes a d3rq state policy file as versions 1, 2, … every few seconds, for
//! `runtime run --follow` to take; prints the wall time of each publish (`published V at T`).
//!
//! ```sh
//! cargo run --release -p runtime-cli --example publish_versions -- \
//!     redis://127.0.0.1:6379/0 models/cartpole_swingup_state.onnx 20 1.0 [first_delay_s]
//! ```

use std::time::{Duration, SystemTime};

use acting::obs_shape::ObsShape;
use anyhow::{bail, Context, Result};
use broker::learner::{LearnerBroker, RunDescription};
use broker::setup::ActorSetup;
use broker::wire::RunShape;

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [url, model, count, every, rest @ ..] = args.as_slice() else {
        bail!("usage: publish_versions BROKER_URL MODEL.onnx COUNT EVERY_S [FIRST_DELAY_S]");
    };
    let count: u64 = count.parse().context("COUNT")?;
    let every = Duration::from_secs_f64(every.parse().context("EVERY_S")?);
    let first = match rest.first() {
        Some(s) => Duration::from_secs_f64(s.parse().context("FIRST_DELAY_S")?),
        None => every,
    };
    let onnx = std::fs::read(model).with_context(|| format!("reading {model}"))?;
    let policy = runtime::Policy::load_bytes(&onnx, model, &runtime::LoadOptions::default())?;
    let info = policy.info();
    let Some(meta) = &info.metadata else {
        bail!("{model} has no d3rq metadata: publish a file `trainer export` wrote");
    };
    if info.obs_kind != runtime::ObsKind::State {
        bail!("{model} is a pixel policy: this helper publishes state policies");
    }
    let task = meta.task.clone();
    let shape = RunShape {
        run: format!("{task}/20261224_000000_s1"),
        task: task.clone(),
        layout: ObsShape::State {
            dim: info.obs_len(),
        },
        action_dim: info.action_dim,
    };
    let description = RunDescription {
        config_toml: String::new(),
        actor: ActorSetup {
            task,
            obs: "state".into(),
            frame_stack: meta.frame_stack as usize,
            action_repeat: meta.action_repeat as usize,
            stddev_schedule: "0.2".into(),
            seed_steps: 0,
            seed: 1,
        },
    };
    let mut broker = LearnerBroker::open(url, shape, description, None)?;
    std::thread::sleep(first);
    for version in 1..=count {
        broker.publish_policy(version, &onnx)?;
        let at = SystemTime::now()
            .duration_since(SystemTime::UNIX_EPOCH)
            .map_or(0.0, |d| d.as_secs_f64());
        println!("published {version} at {at:.6}");
        if version < count {
            std::thread::sleep(every);
        }
    }
    // Keep the run alive until the loop has taken the last one.
    std::thread::sleep(every);
    Ok(())
}
