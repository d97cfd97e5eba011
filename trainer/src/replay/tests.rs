use std::time::Duration;

use super::*;
use crate::rng::Rng;

const H: usize = 4;
const W: usize = 5;
const PIX: ObsShape = ObsShape::Pixels {
    stack: 3,
    height: H,
    width: W,
};

fn frame(value: u8) -> Vec<u8> {
    vec![value; PIX.frame_len()]
}

/// Episode `id` of `len` steps: frame k is filled with `id * 20 + k`, action k is `[k, -k]`,
/// reward k is `rewards[k]`, discount k is `discounts[k]`.
fn pixel_episode(id: u8, rewards: &[f32], discounts: &[f32]) -> Episode {
    let mut ep = Episode::new(PIX, 2);
    ep.start(ObsRef::Frame(&frame(id * 20))).unwrap();
    for k in 0..rewards.len() {
        ep.push(
            &[k as f32, -(k as f32)],
            rewards[k],
            discounts[k],
            ObsRef::Frame(&frame(id * 20 + k as u8 + 1)),
        )
        .unwrap();
    }
    ep
}

#[test]
fn nstep_return_and_discount_match_hand_computed_values() {
    let mut replay = Replay::new(PIX, 2, 64, 3, 0.9);
    replay
        .add_episode(&pixel_episode(
            0,
            &[1.0, 2.0, 3.0, 4.0, 5.0],
            &[1.0, 1.0, 0.5, 1.0, 1.0],
        ))
        .unwrap();
    // DrQ-v2's sums: R = Σ_i (Π_{j<i} γ d_{t+j}) r_{t+i}, γ_n = Π_i γ d_{t+i}.
    // t = 0: R = 1 + 0.9·2 + 0.81·3 = 5.23, γ_n = 0.729·0.5 = 0.3645.
    // t = 1: R = 2 + 0.9·3 + 0.81·0.5·4 = 6.32, γ_n = 0.3645.
    // t = 2: R = 3 + 0.9·0.5·4 + 0.81·0.5·5 = 6.825, γ_n = 0.3645.
    let expected = [(5.23, 0.3645), (6.32, 0.3645), (6.825, 0.3645)];
    for (t, (r, d)) in expected.into_iter().enumerate() {
        let (got_r, got_d) = replay.nstep_return(t);
        assert!(
            (got_r - r).abs() < 1e-5,
            "t={t}: return {got_r}, expected {r}"
        );
        assert!(
            (got_d - d).abs() < 1e-6,
            "t={t}: discount {got_d}, expected {d}"
        );
    }
    // The sampled batch carries the same numbers, with the first action of the window.
    let mut rng = Rng::new(1);
    let batch = replay.sample(64, false, &mut rng).unwrap();
    let BatchObs::Pixels(obs) = &batch.obs else {
        panic!("pixel batch expected")
    };
    let obs_len = PIX.obs_len();
    for b in 0..batch.size {
        let newest = obs[b * obs_len + 2 * PIX.frame_len()] as usize;
        let (r, d) = expected[newest];
        assert!((batch.reward[b] - r).abs() < 1e-5);
        assert!((batch.discount[b] - d).abs() < 1e-6);
        assert_eq!(
            batch.action[2 * b],
            newest as f32,
            "a_t is the action taken at x_t"
        );
    }
}

#[test]
fn only_full_windows_inside_one_episode_are_valid() {
    let mut replay = Replay::new(PIX, 2, 64, 3, 0.99);
    replay
        .add_episode(&pixel_episode(0, &[0.0; 5], &[1.0; 5]))
        .unwrap();
    replay
        .add_episode(&pixel_episode(1, &[0.0; 4], &[1.0; 4]))
        .unwrap();
    // 5 steps → starts t = 0, 1, 2; 4 steps → t = 0, 1. Never across the boundary.
    let valid: Vec<usize> = (0..replay.len())
        .filter(|&s| replay.is_valid_start(s))
        .collect();
    assert_eq!(valid, vec![0, 1, 2, 6, 7]);
    assert_eq!(replay.steps_added(), 9);
    assert_eq!(replay.episodes_added(), 2);
}

#[test]
fn stacks_are_rebuilt_oldest_first_with_the_reset_frame_repeated() {
    let mut replay = Replay::new(PIX, 2, 64, 1, 0.99);
    replay
        .add_episode(&pixel_episode(0, &[0.0; 6], &[1.0; 6]))
        .unwrap();
    let mut rng = Rng::new(2);
    let batch = replay.sample(200, false, &mut rng).unwrap();
    let (BatchObs::Pixels(obs), BatchObs::Pixels(next)) = (&batch.obs, &batch.next_obs) else {
        panic!("pixel batch expected")
    };
    let f = PIX.frame_len();
    let mut seen = [false; 6];
    for b in 0..batch.size {
        let stack = |buf: &[u8]| -> [u8; 3] {
            let base = b * 3 * f;
            [buf[base], buf[base + f], buf[base + 2 * f]]
        };
        let (o, n) = (stack(obs), stack(next));
        let t = o[2];
        seen[t as usize] = true;
        let expect = |t: u8| [t.saturating_sub(2), t.saturating_sub(1), t];
        assert_eq!(o, expect(t));
        assert_eq!(n, expect(t + 1));
        // Whole frames are constant: no mixing of frames inside one plane.
        assert!(obs[b * 3 * f..b * 3 * f + f].iter().all(|&v| v == o[0]));
    }
    assert!(seen.iter().all(|&s| s), "every start drawn: {seen:?}");
}

#[test]
fn wraparound_overwrites_the_oldest_and_never_mixes_episodes() {
    let mut replay = Replay::new(PIX, 2, 8, 3, 0.99);
    replay
        .add_episode(&pixel_episode(1, &[0.0; 5], &[1.0; 5]))
        .unwrap(); // slots 0..6
    replay
        .add_episode(&pixel_episode(2, &[0.0; 5], &[1.0; 5]))
        .unwrap(); // slots 6,7,0..4
                   // Episode 1 keeps only its observations 4 and 5 (slots 4, 5): no full window is left.
    assert_eq!(replay.len(), 8);
    assert_eq!(replay.count_valid(), 3);
    let mut rng = Rng::new(3);
    let batch = replay.sample(100, false, &mut rng).unwrap();
    let BatchObs::Pixels(obs) = &batch.obs else {
        panic!("pixel batch expected")
    };
    let f = PIX.frame_len();
    for b in 0..batch.size {
        for k in 0..3 {
            let v = obs[b * 3 * f + k * f];
            assert!((40..=45).contains(&v), "frame {v} is not from episode 2");
        }
    }
}

#[test]
fn stack_history_overwritten_by_the_ring_makes_a_start_invalid() {
    // Capacity 10, episodes of 6 observations: the second wraps onto the first's start.
    let mut replay = Replay::new(PIX, 2, 10, 1, 0.99);
    replay
        .add_episode(&pixel_episode(1, &[0.0; 5], &[1.0; 5]))
        .unwrap(); // slots 0..6
    replay
        .add_episode(&pixel_episode(2, &[0.0; 5], &[1.0; 5]))
        .unwrap(); // 6..10, 0, 1
                   // Episode 1 keeps slots 2..5 (t = 2..5). t = 2 needs the frame of t = 0 (slot 0, now
                   // episode 2): invalid. t = 3 needs slot 1 (overwritten): invalid. t = 4 needs slots 2 and 3
                   // (intact) and t = 5: valid.
    assert!(!replay.is_valid_start(2));
    assert!(!replay.is_valid_start(3));
    assert!(replay.is_valid_start(4));
}

#[test]
fn uniform_over_valid_transitions() {
    let mut replay = Replay::new(PIX, 2, 64, 2, 0.99);
    replay
        .add_episode(&pixel_episode(0, &[0.0; 6], &[1.0; 6]))
        .unwrap();
    let mut rng = Rng::new(4);
    let mut counts = [0usize; 5];
    for _ in 0..20 {
        let batch = replay.sample(500, false, &mut rng).unwrap();
        let BatchObs::Pixels(obs) = &batch.obs else {
            panic!("pixel batch expected")
        };
        for b in 0..batch.size {
            counts[obs[b * PIX.obs_len() + 2 * PIX.frame_len()] as usize] += 1;
        }
    }
    // 5 valid starts (t = 0..4), 10000 draws: 2000 each, 5 sigma ≈ 200.
    for (t, &c) in counts.iter().enumerate() {
        assert!((1800..2200).contains(&c), "t={t} drawn {c} times");
    }
}

#[test]
fn augmented_stacks_are_shifted_crops() {
    let mut replay = Replay::new(PIX, 2, 64, 1, 0.99);
    // A frame with a gradient so that shifts are visible.
    let mut ep = Episode::new(PIX, 2);
    let gradient: Vec<u8> = (0..PIX.frame_len()).map(|i| (i % 251) as u8).collect();
    ep.start(ObsRef::Frame(&gradient)).unwrap();
    ep.push(&[0.0, 0.0], 0.0, 1.0, ObsRef::Frame(&gradient))
        .unwrap();
    replay.add_episode(&ep).unwrap();
    let mut rng = Rng::new(9);
    let batch = replay.sample(64, true, &mut rng).unwrap();
    let BatchObs::Pixels(obs) = &batch.obs else {
        panic!("pixel batch expected")
    };
    let f = PIX.frame_len();
    let mut distinct = std::collections::HashSet::new();
    for b in 0..batch.size {
        let first = &obs[b * 3 * f..b * 3 * f + f];
        // Some shift reproduces it exactly.
        let mut matched = false;
        for dy in 0..crate::augment::SHIFTS {
            for dx in 0..crate::augment::SHIFTS {
                let mut out = vec![0u8; f];
                crate::augment::shift_into(
                    &gradient,
                    &mut out,
                    3,
                    H,
                    W,
                    crate::augment::Shift { dx, dy },
                );
                matched |= out == first;
            }
        }
        assert!(matched);
        distinct.insert(first.to_vec());
    }
    assert!(distinct.len() > 10, "shifts vary per sample");
}

#[test]
fn state_replay_and_shape_errors() {
    let layout = ObsShape::State { dim: 3 };
    let mut replay = Replay::new(layout, 1, 16, 1, 0.5);
    let mut ep = Episode::new(layout, 1);
    ep.start(ObsRef::State(&[0.0, 0.0, 0.0])).unwrap();
    ep.push(&[0.5], 2.0, 1.0, ObsRef::State(&[1.0, 1.0, 1.0]))
        .unwrap();
    assert!(ep
        .push(&[0.5, 0.1], 2.0, 1.0, ObsRef::State(&[1.0; 3]))
        .is_err());
    assert!(ep.push(&[0.5], 2.0, 1.0, ObsRef::State(&[1.0; 4])).is_err());
    assert!(ep.push(&[0.5], 2.0, 1.0, ObsRef::Frame(&[1; 3])).is_err());
    replay.add_episode(&ep).unwrap();
    let batch = replay.sample(4, true, &mut Rng::new(1)).unwrap();
    assert_eq!(batch.obs, BatchObs::State(vec![0.0; 12]));
    assert_eq!(batch.next_obs, BatchObs::State(vec![1.0; 12]));
    assert_eq!(batch.reward, vec![2.0; 4]);
    assert_eq!(batch.discount, vec![0.5; 4]);

    let mut tiny = Replay::new(PIX, 2, 4, 1, 0.99);
    let err = tiny
        .add_episode(&pixel_episode(0, &[0.0; 5], &[1.0; 5]))
        .unwrap_err();
    assert!(err.to_string().contains("replay_capacity"), "{err}");
    let empty = Replay::new(PIX, 2, 4, 1, 0.99);
    assert!(empty.sample(1, false, &mut Rng::new(1)).is_err());
}

#[test]
fn memory_is_about_one_frame_per_transition() {
    let layout = ObsShape::Pixels {
        stack: 3,
        height: 84,
        width: 84,
    };
    let per = Replay::bytes_per_slot(layout, 1);
    assert_eq!(per, 84 * 84 * 3 + 4 + 20);
    assert!(per < 21_300);
}

#[test]
fn prefetcher_delivers_and_its_rng_state_resumes_the_stream() {
    let mut replay = Replay::new(PIX, 2, 64, 1, 0.99);
    replay
        .add_episode(&pixel_episode(0, &[1.0; 6], &[1.0; 6]))
        .unwrap();
    let replay = SharedReplay::new(replay);
    let pf = Prefetcher::spawn(replay.clone(), 8, true, Rng::new(5), 2, |b| {
        Ok::<_, String>(b)
    });
    let first = pf.next_timeout(Duration::from_secs(10)).unwrap();
    let second = pf.next_timeout(Duration::from_secs(10)).unwrap();
    drop(pf);
    // A new sampler started from the first batch's RNG state draws the second batch again.
    let resumed = Prefetcher::spawn(replay.clone(), 8, true, first.rng_after, 2, |b| {
        Ok::<_, String>(b)
    });
    let again = resumed.next_timeout(Duration::from_secs(10)).unwrap();
    assert_eq!(again.item, second.item);
    assert_ne!(first.item, second.item);
}

#[test]
fn prefetcher_reports_conversion_errors() {
    let mut replay = Replay::new(PIX, 2, 64, 1, 0.99);
    replay
        .add_episode(&pixel_episode(0, &[1.0; 6], &[1.0; 6]))
        .unwrap();
    let pf = Prefetcher::spawn(SharedReplay::new(replay), 8, true, Rng::new(5), 2, |_| {
        Err::<(), _>("no device")
    });
    let err = pf.next_timeout(Duration::from_secs(10)).unwrap_err();
    assert!(err.to_string().contains("no device"), "{err}");
    let empty = Replay::new(PIX, 2, 64, 1, 0.99);
    let pf = Prefetcher::spawn(SharedReplay::new(empty), 8, true, Rng::new(5), 2, |b| {
        Ok::<_, String>(b)
    });
    assert!(matches!(
        pf.next_timeout(Duration::from_millis(50)),
        Err(PrefetchError::Timeout(..))
    ));
}

#[test]
fn saved_replay_loads_identically_and_damage_is_reported() {
    let mut replay = Replay::new(PIX, 2, 16, 2, 0.9);
    replay
        .add_episode(&pixel_episode(1, &[1.0, 2.0, 3.0], &[1.0, 0.5, 1.0]))
        .unwrap();
    replay
        .add_episode(&pixel_episode(2, &[4.0; 9], &[1.0; 9]))
        .unwrap(); // wraps
    let dir = std::env::temp_dir().join(format!("d3rq-replay-{}", std::process::id()));
    let path = dir.join(REPLAY_FILE);
    replay.save(&path).unwrap();
    let back = Replay::load(&path, PIX, 2, 16).unwrap();
    let a = replay.sample(32, true, &mut Rng::new(1)).unwrap();
    let b = back.sample(32, true, &mut Rng::new(1)).unwrap();
    assert_eq!(a, b);
    assert_eq!(back.steps_added(), 12);
    assert!(Replay::load(&path, PIX, 3, 16)
        .unwrap_err()
        .to_string()
        .contains("3"));
    // The capacity is the run's, never the file's: a file claiming another is refused.
    assert!(Replay::load(&path, PIX, 2, 1 << 40)
        .unwrap_err()
        .to_string()
        .contains("replay_capacity is 1099511627776"));
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&path, &bytes[..bytes.len() - 3]).unwrap();
    assert!(Replay::load(&path, PIX, 2, 16)
        .unwrap_err()
        .to_string()
        .contains("truncated"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn saved_replay_holds_only_written_slots_and_old_full_files_still_load() {
    let mut replay = Replay::new(PIX, 2, 1000, 2, 0.9);
    replay
        .add_episode(&pixel_episode(1, &[1.0, 2.0, 3.0], &[1.0, 0.5, 1.0]))
        .unwrap();
    replay
        .add_episode(&pixel_episode(2, &[4.0; 9], &[1.0; 9]))
        .unwrap();
    let dir = std::env::temp_dir().join(format!("d3rq-replay-slots-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (new, old) = (dir.join("new.d3rq"), dir.join("old.d3rq"));
    replay.save(&new).unwrap();
    replay.save_every_slot(&old).unwrap();
    let slot = Replay::bytes_per_slot(PIX, 2) as u64;
    let new_len = std::fs::metadata(&new).unwrap().len();
    assert!(
        new_len < 20 * slot,
        "{new_len} B for {} written slots of {slot} B",
        replay.len()
    );
    assert!(std::fs::metadata(&old).unwrap().len() > 1000 * slot);
    let expected = replay.sample(64, true, &mut Rng::new(3)).unwrap();
    for path in [&new, &old] {
        let back = Replay::load(path, PIX, 2, 1000).unwrap();
        assert_eq!(back.len(), replay.len());
        assert_eq!(back.capacity(), 1000);
        assert_eq!(back.sample(64, true, &mut Rng::new(3)).unwrap(), expected);
    }
    // Slots after the saved ones are empty and stay usable: adding continues at the head.
    let mut back = Replay::load(&new, PIX, 2, 1000).unwrap();
    replay
        .add_episode(&pixel_episode(3, &[5.0; 4], &[1.0; 4]))
        .unwrap();
    back.add_episode(&pixel_episode(3, &[5.0; 4], &[1.0; 4]))
        .unwrap();
    assert_eq!(
        back.sample(64, true, &mut Rng::new(4)).unwrap(),
        replay.sample(64, true, &mut Rng::new(4)).unwrap()
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
