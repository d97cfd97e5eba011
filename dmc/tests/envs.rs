//! The environment wrappers: pixels, frame stack, action repeat, action checks,
//! vectorised stepping.

mod support;

use std::path::PathBuf;

use dmc::{Env, PixelEnv, PixelOptions, StateEnv, VecPixelEnv};

fn xml_dir() -> PathBuf {
    reference_xml()
}

fn reference_xml() -> PathBuf {
    support::reference_dir().join("xml")
}

fn read_png(path: &std::path::Path) -> Vec<u8> {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    buf.truncate(info.buffer_size());
    buf
}

#[test]
fn pixel_reset_frame_is_dm_controls_frame() {
    // reset(0) must reach dm_control's seed-0 state, and the default look must render it
    // exactly as MuJoCo 2.2.2 does for dm_control.
    for (task, camera) in [("cartpole_swingup", 0), ("quadruped_walk", 2)] {
        let Ok(def) = dmc::suite::get(task) else {
            continue;
        };
        let mut env = PixelEnv::new(def, &xml_dir(), PixelOptions::default()).unwrap();
        assert_eq!(def.pixel_camera, camera);
        env.reset(Some(0)).unwrap();
        let expected =
            read_png(&support::reference_dir().join(format!("pixels/mj222/{task}_seed0.png")));
        let diff: u64 = env
            .newest_rgb()
            .iter()
            .zip(&expected)
            .map(|(a, b)| a.abs_diff(*b) as u64)
            .sum();
        assert_eq!(diff, 0, "{task}: reset frame differs from dm_control's");
    }
}

#[test]
fn frames_stack_oldest_first_with_the_first_repeated() {
    let def = dmc::suite::get("cartpole_swingup").unwrap();
    let mut env = PixelEnv::new(def, &xml_dir(), PixelOptions::default()).unwrap();
    assert_eq!(env.observation_shape(), [9, 84, 84]);
    let first = env.reset(Some(3)).unwrap().observation.to_vec();
    let f = 3 * 84 * 84;
    assert_eq!(first[..f], first[f..2 * f]);
    assert_eq!(first[..f], first[2 * f..]);
    let second = env.step(&[1.0]).unwrap().observation.to_vec();
    assert_eq!(
        second[..2 * f],
        first[f..],
        "older frames shift towards the front"
    );
    assert_eq!(
        &second[2 * f..],
        env.newest_frame(),
        "the newest frame comes last"
    );
    assert_ne!(second[2 * f..], first[2 * f..], "the cart moved");
    let third = env.step(&[1.0]).unwrap().observation.to_vec();
    assert_eq!(third[..2 * f], second[f..]);
}

#[test]
fn absurd_stacks_and_repeats_are_refused_before_anything_is_allocated() {
    let def = dmc::suite::get("cartpole_balance").unwrap();
    for (frame_stack, action_repeat) in [(1 << 30, 2), (3, 1 << 31), (65, 2)] {
        let opts = PixelOptions {
            frame_stack,
            action_repeat,
            ..PixelOptions::default()
        };
        let err = PixelEnv::new(def, &xml_dir(), opts).err().expect("refused");
        assert!(
            matches!(err, dmc::Error::PixelOptions(_)) && err.to_string().contains("at most 64"),
            "{err}"
        );
    }
}

#[test]
fn action_repeat_sums_rewards_over_control_steps() {
    let def = dmc::suite::get("cartpole_swingup").unwrap();
    let mut wrapped = StateEnv::new(def, &xml_dir(), 2).unwrap();
    let mut plain = Env::new(def, &xml_dir()).unwrap();
    wrapped.reset(Some(5)).unwrap();
    plain.reset(Some(5)).unwrap();
    for k in 0..10 {
        let a = [(k as f32 * 0.37).sin()];
        let step = wrapped.step(&a).unwrap();
        let (reward, obs) = (step.reward, step.observation.to_vec());
        // [-1, 1] maps to cartpole's own [-1, 1] bounds as action_scale does.
        let task_action = [-1.0 + (a[0] as f64 + 1.0)];
        let r1 = plain.step(&task_action).unwrap().reward.unwrap();
        let r2 = plain.step(&task_action).unwrap().reward.unwrap();
        assert_eq!(reward, r1 + r2);
        let expected: Vec<f32> = plain.observation().iter().map(|&x| x as f32).collect();
        assert_eq!(obs, expected);
    }
}

#[test]
fn bad_actions_are_refused_and_the_env_stays_usable() {
    let def = dmc::suite::get("cartpole_swingup").unwrap();
    let mut env = StateEnv::new(def, &xml_dir(), 2).unwrap();
    env.reset(Some(0)).unwrap();
    let before = env.env().physics().data().qpos().to_vec();
    for bad in [vec![f32::NAN], vec![f32::INFINITY], vec![0.1, 0.2], vec![]] {
        let err = env.step(&bad).expect_err("refused");
        assert!(err.to_string().contains("cartpole_swingup"), "{err}");
    }
    assert_eq!(
        env.env().physics().data().qpos(),
        before.as_slice(),
        "a refused action changes nothing"
    );
    env.step(&[0.5]).unwrap();
}

#[test]
fn out_of_range_actions_are_clamped_by_mujoco_as_in_dm_control() {
    let def = dmc::suite::get("cartpole_swingup").unwrap();
    let mut a = Env::new(def, &xml_dir()).unwrap();
    let mut b = Env::new(def, &xml_dir()).unwrap();
    a.reset(Some(1)).unwrap();
    b.reset(Some(1)).unwrap();
    a.step(&[7.0]).unwrap();
    b.step(&[1.0]).unwrap();
    let (qa, qb) = (a.physics().data().qpos(), b.physics().data().qpos());
    assert_eq!(qa, qb, "ctrl is clamped to ctrlrange");
    // ctrl keeps the raw, unclipped action (rewards that use ctrl see it), as in dm_control.
    assert_eq!(a.physics().data().ctrl(), &[7.0]);
}

#[test]
fn vectorised_envs_match_single_envs() {
    let def = dmc::suite::get("cartpole_swingup").unwrap();
    let opts = PixelOptions {
        look: dmc::Look::Fast,
        ..PixelOptions::default()
    };
    let mut vec_env = VecPixelEnv::new(def, &xml_dir(), opts.clone(), 2).unwrap();
    let mut singles: Vec<PixelEnv> = (0..2)
        .map(|_| PixelEnv::new(def, &xml_dir(), opts.clone()).unwrap())
        .collect();
    let obs = vec_env.reset(&[Some(10), Some(11)]).unwrap().to_vec();
    let n = vec_env.observation_len();
    for (i, s) in singles.iter_mut().enumerate() {
        assert_eq!(
            &obs[i * n..(i + 1) * n],
            s.reset(Some(10 + i as u32)).unwrap().observation
        );
    }
    for k in 0..5 {
        let actions = [0.3 * k as f32 - 0.5, -0.2];
        let (obs, results) = vec_env.step(&actions).unwrap();
        let (obs, results) = (obs.to_vec(), results.to_vec());
        for (i, s) in singles.iter_mut().enumerate() {
            let step = s.step(&actions[i..i + 1]).unwrap();
            assert_eq!(&obs[i * n..(i + 1) * n], step.observation);
            assert_eq!(results[i].reward, step.reward);
        }
    }
    assert!(vec_env.step(&[0.0]).is_err(), "wrong number of actions");
    vec_env.step(&[0.0, 0.0]).unwrap();
}
