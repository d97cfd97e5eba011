//! The episode message actors send through the broker: a small JSON header (run, task, shapes,
//! who collected it) and the episode's arrays, zstd-compressed, with a CRC of the uncompressed
//! bytes. Decoding checks everything against the run before allocating, so a message of another
//! run, task, shape or protocol version, or a torn one, is dropped with its reason.

use acting::obs_shape::ObsShape;
use serde::{Deserialize, Serialize};

use crate::error::WireError;
use acting::episode::Episode;

/// Version of the episode and policy formats and of the key layout; actors and learner must
/// speak the same one. 4: actors report their episodes in progress (key `acting`,
/// [`crate::pace`]) and the limits' `steps` count them. 3: policy versions are exported ONNX (key `policy`; 2 published raw
/// weights under `weights`) and the run's description holds the actors' setup (`actor`).
/// 2: the header's observation layout is [`ObsShape`]'s form (1 wrote `{"kind": "pixels", …}`).
pub const PROTOCOL_VERSION: u32 = 4;

const EPISODE_MAGIC: &[u8; 8] = b"D3RQEPI\0";

/// zstd level for episodes: level 1 already removes most of a DMC frame's redundancy (flat
/// backgrounds) at several hundred MB/s, far above what a renderer produces.
const ZSTD_LEVEL: i32 = 1;

/// Longest episode accepted (agent steps): DMC episodes are 1000 / action_repeat steps; the
/// bound keeps a hostile header from making the learner allocate without limit.
pub const MAX_EPISODE_STEPS: usize = 100_000;

/// What a run's episodes must match.
#[derive(Debug, Clone, PartialEq)]
pub struct RunShape {
    /// Run id.
    pub run: String,
    /// Task name.
    pub task: String,
    /// Observation layout.
    pub layout: ObsShape,
    /// Action dimension.
    pub action_dim: usize,
}

/// Who collected an episode and what it scored.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeInfo {
    /// The actor id the broker gave it.
    pub actor: u64,
    /// A random id of the actor process (actor ids restart with a broker that lost its data;
    /// this keeps two processes apart).
    pub instance: u64,
    /// The actor's episode counter, from 1 (with `instance`, what makes an episode unique).
    pub seq: u64,
    /// Sum of rewards.
    pub episode_return: f64,
    /// Seconds the actor spent on it.
    pub seconds: f64,
    /// Version of the policy that acted (0: uniform seed actions only).
    pub policy_version: u64,
}

#[derive(Debug, Serialize, Deserialize)]
struct Header {
    run: String,
    task: String,
    layout: ObsShape,
    action_dim: usize,
    steps: usize,
    raw_bytes: usize,
    crc32: u32,
    info: EpisodeInfo,
}

fn push_f32s(out: &mut Vec<u8>, values: &[f32]) {
    for v in values {
        out.extend_from_slice(&v.to_le_bytes());
    }
}

fn read_f32s(bytes: &[u8]) -> Vec<f32> {
    bytes
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect()
}

/// Bytes of one episode's arrays of `steps` steps, uncompressed.
pub fn raw_len(layout: ObsShape, action_dim: usize, steps: usize) -> usize {
    let obs = match layout {
        ObsShape::Pixels { .. } => layout.frame_len(),
        ObsShape::State { dim } => 4 * dim,
    };
    (steps + 1) * obs + steps * 4 * (action_dim + 2)
}

/// Encodes a finished episode of run `shape`.
pub fn encode_episode(shape: &RunShape, episode: &Episode, info: EpisodeInfo) -> Vec<u8> {
    let steps = episode.len();
    let mut raw = Vec::with_capacity(raw_len(shape.layout, shape.action_dim, steps));
    match shape.layout {
        ObsShape::Pixels { .. } => raw.extend_from_slice(episode.frames()),
        ObsShape::State { .. } => push_f32s(&mut raw, episode.states()),
    }
    push_f32s(&mut raw, episode.actions());
    push_f32s(&mut raw, episode.rewards());
    push_f32s(&mut raw, episode.discounts());
    let header = Header {
        run: shape.run.clone(),
        task: shape.task.clone(),
        layout: shape.layout,
        action_dim: shape.action_dim,
        steps,
        raw_bytes: raw.len(),
        crc32: crc32fast::hash(&raw),
        info,
    };
    // A struct of plain fields always serialises.
    let header = serde_json::to_vec(&header).unwrap_or_default();
    // Compressing into memory cannot fail but for allocation, which aborts anyway.
    let body = zstd::bulk::compress(&raw, ZSTD_LEVEL).unwrap_or_default();
    join_message(EPISODE_MAGIC, &header, &body)
}

/// `magic | version | header length | header | body`: the framing of every broker message
/// ([`split_message`] reads it back).
pub(crate) fn join_message(magic: &[u8; 8], header: &[u8], body: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(16 + header.len() + body.len());
    out.extend_from_slice(magic);
    out.extend_from_slice(&PROTOCOL_VERSION.to_le_bytes());
    out.extend_from_slice(&(header.len() as u32).to_le_bytes());
    out.extend_from_slice(header);
    out.extend_from_slice(body);
    out
}

/// Splits `magic | version | header length | header | body`, checking magic and version.
pub(crate) fn split_message<'a>(
    bytes: &'a [u8],
    magic: &[u8; 8],
    what: &'static str,
) -> Result<(&'a [u8], &'a [u8]), WireError> {
    if bytes.len() < 16 || &bytes[..8] != magic {
        return Err(WireError::Magic { what });
    }
    let word =
        |at: usize| u32::from_le_bytes([bytes[at], bytes[at + 1], bytes[at + 2], bytes[at + 3]]);
    let version = word(8);
    if version != PROTOCOL_VERSION {
        return Err(WireError::Version {
            got: version,
            expected: PROTOCOL_VERSION,
        });
    }
    let header_len = word(12) as usize;
    if header_len > bytes.len() - 16 {
        return Err(WireError::Corrupt(format!(
            "header of {header_len} bytes in a message of {}",
            bytes.len()
        )));
    }
    Ok((&bytes[16..16 + header_len], &bytes[16 + header_len..]))
}

fn mismatch(
    what: &'static str,
    got: impl std::fmt::Debug,
    expected: impl std::fmt::Debug,
) -> WireError {
    WireError::WrongShape {
        what,
        got: format!("{got:?}"),
        expected: format!("{expected:?}"),
    }
}

/// Decodes an episode message, checking it belongs to run `shape`.
pub fn decode_episode(shape: &RunShape, bytes: &[u8]) -> Result<(Episode, EpisodeInfo), WireError> {
    let (header, body) = split_message(bytes, EPISODE_MAGIC, "episode")?;
    let header: Header =
        serde_json::from_slice(header).map_err(|e| WireError::Corrupt(format!("header: {e}")))?;
    if header.run != shape.run {
        return Err(WireError::WrongRun {
            got: header.run,
            expected: shape.run.clone(),
        });
    }
    if header.task != shape.task {
        return Err(mismatch("task", header.task, &shape.task));
    }
    let layout = header.layout;
    if layout != shape.layout {
        return Err(mismatch("observation layout", layout, shape.layout));
    }
    if header.action_dim != shape.action_dim {
        return Err(mismatch(
            "action dimension",
            header.action_dim,
            shape.action_dim,
        ));
    }
    if header.steps == 0 || header.steps > MAX_EPISODE_STEPS {
        return Err(WireError::Corrupt(format!(
            "{} steps (1 to {MAX_EPISODE_STEPS} expected)",
            header.steps
        )));
    }
    let expected = raw_len(layout, shape.action_dim, header.steps);
    if header.raw_bytes != expected {
        return Err(WireError::Corrupt(format!(
            "{} bytes of arrays declared, {} steps need {expected}",
            header.raw_bytes, header.steps
        )));
    }
    // The capacity bound makes zstd refuse to grow past what the header, checked above, allows.
    let raw = zstd::bulk::decompress(body, expected)
        .map_err(|e| WireError::Corrupt(format!("compressed arrays: {e}")))?;
    if raw.len() != expected {
        return Err(WireError::Corrupt(format!(
            "{} bytes of arrays, {expected} expected",
            raw.len()
        )));
    }
    if crc32fast::hash(&raw) != header.crc32 {
        return Err(WireError::Corrupt("CRC mismatch".into()));
    }
    let steps = header.steps;
    let a = shape.action_dim;
    let mut episode = Episode::new(layout, a);
    let (obs, rest) = match layout {
        ObsShape::Pixels { .. } => raw.split_at((steps + 1) * layout.frame_len()),
        ObsShape::State { dim } => raw.split_at((steps + 1) * 4 * dim),
    };
    let (actions, rest) = rest.split_at(steps * a * 4);
    let (rewards, discounts) = rest.split_at(steps * 4);
    let (actions, rewards, discounts) =
        (read_f32s(actions), read_f32s(rewards), read_f32s(discounts));
    let states = match layout {
        ObsShape::State { .. } => read_f32s(obs),
        ObsShape::Pixels { .. } => Vec::new(),
    };
    let obs_at = |i: usize| match layout {
        ObsShape::Pixels { .. } => {
            let n = layout.frame_len();
            acting::episode::ObsRef::Frame(&obs[i * n..(i + 1) * n])
        }
        ObsShape::State { dim } => acting::episode::ObsRef::State(&states[i * dim..(i + 1) * dim]),
    };
    let shape_err = |e: acting::episode::EpisodeShapeError| WireError::Corrupt(e.to_string());
    episode.start(obs_at(0)).map_err(shape_err)?;
    for t in 0..steps {
        episode
            .push(
                &actions[t * a..(t + 1) * a],
                rewards[t],
                discounts[t],
                obs_at(t + 1),
            )
            .map_err(shape_err)?;
    }
    Ok((episode, header.info))
}

#[cfg(test)]
mod tests {
    use super::*;
    use acting::episode::ObsRef;

    fn pixel_shape() -> RunShape {
        RunShape {
            run: "cartpole_balance/20261216_000000_s1".into(),
            task: "cartpole_balance".into(),
            layout: ObsShape::Pixels {
                stack: 3,
                height: 8,
                width: 8,
            },
            action_dim: 2,
        }
    }

    fn pixel_episode(shape: &RunShape, steps: usize) -> Episode {
        let n = shape.layout.frame_len();
        let frame =
            |k: usize| -> Vec<u8> { (0..n).map(|i| ((i * 7 + k * 13) % 251) as u8).collect() };
        let mut e = Episode::new(shape.layout, shape.action_dim);
        e.start(ObsRef::Frame(&frame(0))).unwrap();
        for k in 1..=steps {
            e.push(
                &[0.25 * k as f32, -0.5],
                k as f32 * 0.1,
                1.0,
                ObsRef::Frame(&frame(k)),
            )
            .unwrap();
        }
        e
    }

    fn info() -> EpisodeInfo {
        EpisodeInfo {
            actor: 3,
            instance: 77,
            seq: 5,
            episode_return: 1.5,
            seconds: 2.0,
            policy_version: 4,
        }
    }

    #[test]
    fn an_episode_round_trips_byte_for_byte() {
        let shape = pixel_shape();
        let e = pixel_episode(&shape, 5);
        let bytes = encode_episode(&shape, &e, info());
        let (back, got) = decode_episode(&shape, &bytes).unwrap();
        assert_eq!(got, info());
        assert_eq!(back.frames(), e.frames());
        assert_eq!(back.actions(), e.actions());
        assert_eq!(back.rewards(), e.rewards());
        assert_eq!(back.discounts(), e.discounts());
        assert_eq!(back.observations(), 6);

        let state = RunShape {
            layout: ObsShape::State { dim: 3 },
            ..shape
        };
        let mut s = Episode::new(state.layout, 2);
        s.start(ObsRef::State(&[1.0, f32::MIN_POSITIVE, -3.5]))
            .unwrap();
        s.push(&[0.1, 0.2], 0.5, 0.0, ObsRef::State(&[4.0, 5.0, 6.0]))
            .unwrap();
        let (back, _) = decode_episode(&state, &encode_episode(&state, &s, info())).unwrap();
        assert_eq!(back.states(), s.states());
    }

    #[test]
    fn other_runs_shapes_versions_and_torn_messages_are_refused_with_a_reason() {
        let shape = pixel_shape();
        let bytes = encode_episode(&shape, &pixel_episode(&shape, 4), info());
        let other_run = RunShape {
            run: "other".into(),
            ..shape.clone()
        };
        assert!(matches!(
            decode_episode(&other_run, &bytes),
            Err(WireError::WrongRun { .. })
        ));
        let other_task = RunShape {
            task: "walker_walk".into(),
            ..shape.clone()
        };
        let e = decode_episode(&other_task, &bytes).unwrap_err();
        assert!(e.to_string().contains("task"), "{e}");
        let other_dim = RunShape {
            action_dim: 6,
            ..shape.clone()
        };
        assert!(decode_episode(&other_dim, &bytes)
            .unwrap_err()
            .to_string()
            .contains("action dimension"));

        let mut newer = bytes.clone();
        newer[8] = 9;
        assert_eq!(
            decode_episode(&shape, &newer).unwrap_err(),
            WireError::Version {
                got: 9,
                expected: PROTOCOL_VERSION
            }
        );
        assert!(matches!(
            decode_episode(&shape, b"hello"),
            Err(WireError::Magic { .. })
        ));
        // Every truncation and a flipped byte in the body are refused, never a panic.
        for cut in 0..bytes.len() {
            assert!(
                decode_episode(&shape, &bytes[..cut]).is_err(),
                "cut at {cut}"
            );
        }
        let mut flipped = bytes.clone();
        let last = flipped.len() - 3;
        flipped[last] ^= 0x40;
        assert!(decode_episode(&shape, &flipped).is_err());
    }

    #[test]
    fn a_header_that_declares_a_huge_episode_is_refused_before_allocating() {
        let shape = pixel_shape();
        let header = serde_json::json!({
            "run": shape.run, "task": shape.task,
            "layout": {"Pixels": {"stack": 3, "height": 8, "width": 8}},
            "action_dim": 2, "steps": 1usize << 40, "raw_bytes": 1usize << 50, "crc32": 0,
            "info": info(),
        });
        let header = serde_json::to_vec(&header).unwrap();
        let bytes = join_message(EPISODE_MAGIC, &header, &[]);
        let e = decode_episode(&shape, &bytes).unwrap_err();
        assert!(e.to_string().contains("steps"), "{e}");
    }
}
