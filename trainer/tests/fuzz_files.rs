//! Fuzzing what the trainer reads from outside: checkpoint and saved-replay files (the
//! container, its JSON metadata and the arrays or libtorch blob behind it) and the broker's
//! episode and policy-version messages. Each mutant must load or be refused with an error — never a
//! panic, an abort, a hang, or an allocation of what a file merely declares. Structure-aware
//! mutants change the JSON metadata or the payload and then fix the lengths and CRCs, so they
//! get past the integrity checks to the parsers behind them. ≈ 20 s per target here; hours by
//! hand with `D3RQ_FUZZ_SECONDS` (see the fuzzkit crate).

mod common;

use std::path::Path;
use trainer::obs_shape::ObsShape;

use fuzzkit::{Campaign, CappedAlloc, Mutator, Outcome};
use trainer::broker::policy::{decode_policy, encode_policy};
use trainer::broker::wire::{decode_episode, encode_episode, EpisodeInfo, RunShape};
use trainer::checkpoint::{self, Counters, TrainState};
use trainer::container::HEADER_LEN;
use trainer::replay::{Episode, ObsRef, Replay};
use trainer::rng::Rng;

use common::scratch;

#[global_allocator]
static ALLOC: CappedAlloc = CappedAlloc::new(1 << 30);

const PIX: ObsShape = ObsShape::Pixels {
    stack: 3,
    height: 6,
    width: 6,
};
const STATE: ObsShape = ObsShape::State { dim: 5 };

fn episode(layout: ObsShape, steps: usize, seed: u8) -> Episode {
    let mut ep = Episode::new(layout, 2);
    let frame = |k: usize| vec![seed.wrapping_add(k as u8); layout.frame_len()];
    let state = |k: usize| vec![k as f32 * 0.1; layout.obs_len()];
    match layout {
        ObsShape::Pixels { .. } => ep.start(ObsRef::Frame(&frame(0))).unwrap(),
        ObsShape::State { .. } => ep.start(ObsRef::State(&state(0))).unwrap(),
    }
    for k in 1..=steps {
        let a = [0.5, -0.5];
        match layout {
            ObsShape::Pixels { .. } => ep.push(&a, 1.0, 1.0, ObsRef::Frame(&frame(k))),
            ObsShape::State { .. } => ep.push(&a, 1.0, 1.0, ObsRef::State(&state(k))),
        }
        .unwrap();
    }
    ep
}

/// Container surgery: (payload) of a file, and a file around a payload with a correct header.
fn payload(file: &[u8]) -> Option<&[u8]> {
    file.get(HEADER_LEN as usize..)
}

fn rewrap(file: &[u8], payload: &[u8]) -> Vec<u8> {
    let mut out = file[..12].to_vec();
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&crc32fast::hash(payload).to_le_bytes());
    out.extend_from_slice(payload);
    out
}

/// Mutates a container file's payload (`u64` metadata length, JSON metadata, the rest) and
/// fixes its header, so the mutant passes the length and CRC checks.
fn mutate_container(m: &mut Mutator, file: &[u8]) -> Option<Vec<u8>> {
    let p = payload(file)?;
    let meta_len = u64::from_le_bytes(p.get(..8)?.try_into().ok()?) as usize;
    let meta = p.get(8..8 + meta_len)?;
    let rest = &p[8 + meta_len..];
    let (meta, rest) = match m.below(3) {
        0 => (m.mutate_json(meta)?, rest.to_vec()),
        1 => (meta.to_vec(), m.mutate_bytes(rest, &[])),
        _ => (m.mutate_json(meta)?, m.mutate_bytes(rest, &[])),
    };
    let mut new = (meta.len() as u64).to_le_bytes().to_vec();
    new.extend_from_slice(&meta);
    new.extend_from_slice(&rest);
    Some(rewrap(file, &new))
}

/// Broker messages: magic (8), `u64` header length, JSON header, body.
fn mutate_message(m: &mut Mutator, msg: &[u8]) -> Option<Vec<u8>> {
    let len = u64::from_le_bytes(msg.get(8..16)?.try_into().ok()?) as usize;
    let header = msg.get(16..16 + len)?;
    let header = m.mutate_json(header)?;
    let mut out = msg[..8].to_vec();
    out.extend_from_slice(&(header.len() as u64).to_le_bytes());
    out.extend_from_slice(&header);
    out.extend_from_slice(&msg[16 + len..]);
    Some(out)
}

fn write_input(path: &Path, bytes: &[u8]) {
    std::fs::write(path, bytes).unwrap_or_else(|e| panic!("writing {}: {e}", path.display()));
}

fn blank(msg: String, path: &Path) -> Outcome {
    Outcome::Refused(msg.replace(&path.display().to_string(), "FILE"))
}

#[test]
fn replay_file_mutants_load_or_are_refused() {
    let dir = scratch("replay");
    let mut corpus = Vec::new();
    for (i, layout) in [PIX, STATE].into_iter().enumerate() {
        let mut replay = Replay::new(layout, 2, 64, 3, 0.99);
        replay.add_episode(&episode(layout, 10, 1)).unwrap();
        replay.add_episode(&episode(layout, 7, 50)).unwrap();
        let p = dir.join(format!("corpus{i}.d3rq"));
        replay.save(&p).unwrap();
        corpus.push(std::fs::read(&p).unwrap());
    }
    let path = dir.join("mutant.d3rq");
    let report = Campaign::new("replay", 20).allocator(&ALLOC).run(
        &corpus,
        Some(&mutate_container),
        |bytes| {
            write_input(&path, bytes);
            // The run's layout is what the file must match; try both.
            let mut last = None;
            for layout in [PIX, STATE] {
                match Replay::load(&path, layout, 2, 64) {
                    Ok(replay) => {
                        // A loaded replay must sample or say why not.
                        let mut rng = Rng::new(3);
                        return match replay.sample(8, true, &mut rng) {
                            Ok(_) => Outcome::Accepted,
                            Err(e) => Outcome::Refused(format!("sample: {e}")),
                        };
                    }
                    Err(e) => last = Some(e.to_string()),
                }
            }
            blank(last.unwrap_or_default(), &path)
        },
    );
    let _ = std::fs::remove_dir_all(&dir);
    report.assert_clean();
}

#[test]
fn checkpoint_file_mutants_load_or_are_refused() {
    let dir = scratch("checkpoint");
    let state = TrainState {
        counters: Counters {
            global_step: 500,
            global_episode: 1,
            updates: 10,
            wall_seconds: 1.5,
            resumes: 0,
        },
        sampler_rng: Rng::new(1),
        actor_rngs: vec![Rng::new(2), Rng::new(3)],
        config_toml: "task = \"cartpole_swingup\"\n".into(),
        last_eval_frame: Some(0),
        has_replay: true,
        broker: None,
    };
    let tensors = vec![
        (
            "encoder.w".to_string(),
            tch::Tensor::from_slice(&[1f32, 2.0, 3.0, 4.0]).reshape([2, 2]),
        ),
        ("actor.b".to_string(), tch::Tensor::from_slice(&[0.5f32])),
    ];
    let p = dir.join("corpus.d3rq");
    checkpoint::save(&p, &state, &tensors).unwrap();
    let corpus = vec![std::fs::read(&p).unwrap()];
    let path = dir.join("mutant.d3rq");
    let report = Campaign::new("checkpoint", 20).allocator(&ALLOC).run(
        &corpus,
        Some(&mutate_container),
        |bytes| {
            write_input(&path, bytes);
            match checkpoint::load(&path) {
                Ok(_) => Outcome::Accepted,
                Err(e) => blank(e.to_string(), &path),
            }
        },
    );
    let _ = std::fs::remove_dir_all(&dir);
    report.assert_clean();
}

#[test]
fn broker_message_mutants_decode_or_are_refused() {
    let shape = |layout| RunShape {
        run: "cartpole_swingup/20261216_000000_s1".into(),
        task: "cartpole_swingup".into(),
        layout,
        action_dim: 2,
    };
    let info = EpisodeInfo {
        actor: 1,
        instance: 77,
        seq: 3,
        episode_return: 12.5,
        seconds: 0.5,
        policy_version: 4,
    };
    let onnx: Vec<u8> = (0..200u32).map(|i| (i * 31 % 256) as u8).collect();
    let corpus = vec![
        encode_episode(&shape(PIX), &episode(PIX, 12, 9), info.clone()),
        encode_episode(&shape(STATE), &episode(STATE, 12, 9), info),
        encode_policy(5, &onnx),
    ];
    let report = Campaign::new("broker-messages", 20).allocator(&ALLOC).run(
        &corpus,
        Some(&mutate_message),
        |bytes| {
            if bytes.starts_with(b"D3RQPOL\0") {
                return Outcome::of(decode_policy(bytes));
            }
            let pix = decode_episode(&shape(PIX), bytes);
            if pix.is_ok() {
                return Outcome::Accepted;
            }
            Outcome::of(decode_episode(&shape(STATE), bytes))
        },
    );
    report.assert_clean();
}
