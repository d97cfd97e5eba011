//! `trainer-lab parity-bundle` records what DrQ-v2's own update is then fed
//! (`trainer/bench/drqv2_parity.py`). Replayed here through our own learner, the bundle must give
//! back our run bit for bit: the same initial weights from the seed, the same augmented batch
//! from the unshifted observations and the recorded shifts, the same losses and weights. A
//! bundle that misrecorded a shift, the noise or the std would compare DrQ-v2 against something
//! we never ran.

mod common;

use std::collections::HashMap;

use tch::{Device, Tensor};

use common::{lab, run_ok, scratch};
use trainer::agent::{Agent, AgentSpec, Batch};
use trainer::augment::{shift_into, Shift};
use trainer::config::{Config, ConvKernels, Precision, UserLayers};
use trainer::obs_shape::ObsShape;

const BATCH: i64 = 8;
const UPDATES: usize = 2;

/// The spec `parity-bundle --variant f32-cl` builds: train's defaults for pixel
/// cartpole_swingup with the scalar critic, f32 channels-last libtorch convolutions.
fn spec() -> AgentSpec {
    let layers = UserLayers {
        sets: vec![
            "task=cartpole_swingup".into(),
            "obs=pixels".into(),
            "critic=scalar".into(),
            format!("batch_size={BATCH}"),
        ],
        ..Default::default()
    };
    let mut config = Config::resolve(&layers).unwrap();
    config.precision = Precision::F32;
    config.mlp_precision = Precision::F32;
    config.channels_last = true;
    config.conv_kernels = ConvKernels::Libtorch;
    let obs = ObsShape::Pixels {
        stack: 3,
        height: 84,
        width: 84,
    };
    AgentSpec::from_config(&config, obs, 1)
}

/// `u8[B, C, H, W]` shifted per sample by `shifts` (`f32[B, 2]`: dx, dy).
fn shifted(obs: &Tensor, shifts: &Tensor) -> Tensor {
    let (b, c, h, w) = obs.size4().unwrap();
    let src = Vec::<u8>::try_from(obs.reshape([-1])).unwrap();
    let s = Vec::<f32>::try_from(shifts.reshape([-1])).unwrap();
    let len = (c * h * w) as usize;
    let mut out = vec![0u8; src.len()];
    for i in 0..b as usize {
        let shift = Shift {
            dx: s[2 * i] as usize,
            dy: s[2 * i + 1] as usize,
        };
        shift_into(
            &src[i * len..(i + 1) * len],
            &mut out[i * len..(i + 1) * len],
            c as usize,
            h as usize,
            w as usize,
            shift,
        );
    }
    // Laid out channels-last, as `Batch::from_host` lays out the batches of this variant.
    let nchw = Tensor::from_slice(&out).view([b, c, h, w]);
    nchw.permute([0, 2, 3, 1])
        .contiguous()
        .permute([0, 3, 1, 2])
}

fn assert_weights_equal(agent: &Agent, bundle: &HashMap<String, Tensor>, prefix: &str) {
    let mut seen = 0;
    for (name, t) in agent.state_tensors() {
        if name.starts_with("opt.") || name == "agent.updates" {
            continue;
        }
        let key = format!("{prefix}.{name}");
        let stored = bundle
            .get(&key)
            .unwrap_or_else(|| panic!("bundle lacks {key}"));
        assert!(t.equal(stored), "{key} differs from our replay");
        seen += 1;
    }
    assert!(seen >= 30, "only {seen} weights compared");
}

#[test]
fn the_bundle_replays_to_our_own_updates_bit_for_bit() {
    let dir = scratch("parity-bundle");
    let path = dir.join("bundle.npz");
    run_ok(
        lab()
            .args([
                "parity-bundle",
                "--episodes",
                "1",
                "--updates",
                &UPDATES.to_string(),
            ])
            .args([
                "--batch",
                &BATCH.to_string(),
                "--threads",
                "1",
                "--variant",
                "f32-cl",
            ])
            .arg("--out")
            .arg(&path),
    );
    let bundle: HashMap<String, Tensor> = Tensor::read_npz(&path).unwrap().into_iter().collect();
    let get = |k: &str| {
        bundle
            .get(k)
            .unwrap_or_else(|| panic!("bundle lacks {k}"))
            .shallow_clone()
    };
    assert_eq!(get("config.updates").double_value(&[0]), UPDATES as f64);

    tch::set_num_threads(1);
    tch::manual_seed(0);
    let mut agent = Agent::new(spec(), Device::Cpu);
    assert_weights_equal(&agent, &bundle, "init");
    for i in 1..=UPDATES {
        let u = |field: &str| get(&format!("u{i}.{field}"));
        let batch = Batch {
            obs: shifted(&u("obs"), &u("obs_shift")),
            next_obs: shifted(&u("next_obs"), &u("next_obs_shift")),
            action: u("action"),
            reward: u("reward"),
            discount: u("discount"),
            target_noise: u("target_noise"),
            actor_noise: u("actor_noise"),
        };
        let v = agent
            .update(&batch, u("std").double_value(&[0]))
            .unwrap()
            .values()
            .unwrap();
        assert_eq!(
            v.critic_loss,
            u("critic_loss").double_value(&[0]),
            "update {i}"
        );
        assert_eq!(
            v.actor_loss,
            u("actor_loss").double_value(&[0]),
            "update {i}"
        );
        if i == 1 {
            assert_weights_equal(&agent, &bundle, "after_first");
        }
    }
    assert_weights_equal(&agent, &bundle, "after_last");
}
