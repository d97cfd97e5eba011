//! Checkpoints: the agent's tensors (weights of encoder, actor, critic and target critic, the
//! three Adam states) plus the training counters, RNG states and the resolved config, in one
//! [`container`](crate::container) file written atomically.

use std::io::Cursor;
use std::path::Path;

use serde::{Deserialize, Serialize};
use tch::Tensor;

use crate::container::{self, ContainerError, CHECKPOINT};
use crate::fsio::WriteError;
use crate::rng::Rng;

/// File name of the checkpoint inside a run directory.
pub const CHECKPOINT_FILE: &str = "checkpoint.d3rq";

/// Counters of a run.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Counters {
    /// Agent steps taken (over all actors).
    pub global_step: u64,
    /// Episodes finished (over all actors).
    pub global_episode: u64,
    /// Learner updates done.
    pub updates: u64,
    /// Training wall time so far, seconds (summed over resumes).
    pub wall_seconds: f64,
    /// Times the run was resumed.
    pub resumes: u32,
}

/// Everything besides tensors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainState {
    /// Counters at the time of the checkpoint.
    pub counters: Counters,
    /// The replay sampler's RNG (state after the last batch the learner used).
    pub sampler_rng: Rng,
    /// Each actor's RNG (exploration noise, uniform seed actions, episode seeds).
    pub actor_rngs: Vec<Rng>,
    /// The resolved config as TOML.
    pub config_toml: String,
    /// Frame of the last evaluation (so a resume does not repeat it).
    pub last_eval_frame: Option<u64>,
    /// Whether `replay.d3rq` was saved with this checkpoint.
    pub has_replay: bool,
    /// With remote actors: where the learner was in the broker's episode stream. Absent in
    /// runs without a broker (and in checkpoints written before it existed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub broker: Option<crate::broker::BrokerCursor>,
}

/// A loaded checkpoint.
#[derive(Debug)]
pub struct Checkpoint {
    /// Counters, RNGs, config.
    pub state: TrainState,
    /// Named tensors (CPU).
    pub tensors: Vec<(String, Tensor)>,
}

impl Checkpoint {
    /// Looks a tensor up by name.
    pub fn tensor(&self, name: &str) -> Option<&Tensor> {
        self.tensors.iter().find(|(k, _)| k == name).map(|(_, t)| t)
    }
}

/// Why a checkpoint could not be saved or loaded.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    /// The container is unreadable (missing, truncated, corrupt, foreign).
    #[error(transparent)]
    Container(#[from] ContainerError),
    /// Writing failed.
    #[error(transparent)]
    Write(#[from] WriteError),
    /// libtorch could not (de)serialise the tensors.
    #[error("checkpoint tensors: {0}")]
    Torch(#[from] tch::TchError),
}

/// Saves `state` and `tensors` to `path` atomically.
pub fn save(
    path: &Path,
    state: &TrainState,
    tensors: &[(String, Tensor)],
) -> Result<(), CheckpointError> {
    let meta = serde_json::to_vec(state).map_err(|e| WriteError {
        path: path.to_path_buf(),
        source: std::io::Error::other(e),
    })?;
    let cpu: Vec<(String, Tensor)> = tch::no_grad(|| {
        tensors
            .iter()
            .map(|(k, t)| (k.clone(), t.to_device(tch::Device::Cpu)))
            .collect()
    });
    let mut blob = Vec::new();
    Tensor::save_multi_to_stream(&cpu, &mut blob)?;
    container::write(path, CHECKPOINT, |w| {
        w.write_all(&(meta.len() as u64).to_le_bytes())?;
        w.write_all(&meta)?;
        w.write_all(&blob)
    })?;
    Ok(())
}

/// Loads and verifies a checkpoint.
pub fn load(path: &Path) -> Result<Checkpoint, CheckpointError> {
    let payload = container::read(path, CHECKPOINT)?;
    let bad = |reason: String| ContainerError::Payload {
        path: path.to_path_buf(),
        reason,
    };
    if payload.len() < 8 {
        return Err(bad("payload shorter than its metadata length".into()).into());
    }
    let mut len = [0u8; 8];
    len.copy_from_slice(&payload[..8]);
    let meta_len = u64::from_le_bytes(len) as usize;
    let meta_end = 8usize.checked_add(meta_len).filter(|&e| e <= payload.len());
    let Some(meta_end) = meta_end else {
        return Err(bad(format!("metadata length {meta_len} exceeds the payload")).into());
    };
    let state: TrainState =
        serde_json::from_slice(&payload[8..meta_end]).map_err(|e| bad(format!("metadata: {e}")))?;
    let tensors = Tensor::load_multi_from_stream(Cursor::new(&payload[meta_end..]))?;
    Ok(Checkpoint { state, tensors })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn save_load_round_trip_and_corruption_is_reported() {
        crate::test_threads();
        let dir = std::env::temp_dir().join(format!("d3rq-ckpt-{}", std::process::id()));
        let path = dir.join(CHECKPOINT_FILE);
        let state = TrainState {
            counters: Counters {
                global_step: 1234,
                global_episode: 2,
                updates: 99,
                wall_seconds: 12.5,
                resumes: 1,
            },
            sampler_rng: Rng::new(3),
            actor_rngs: vec![Rng::new(4), Rng::new(5)],
            config_toml: "task = \"cartpole_swingup\"\n".into(),
            last_eval_frame: Some(2000),
            has_replay: false,
            broker: Some(crate::broker::BrokerCursor {
                run: "cartpole_swingup/x_s1".into(),
                last_id: "1765900000000-3".into(),
                seen: [("00ff".to_string(), 4)].into(),
                max_actor: 2,
                received_steps: 1500,
            }),
        };
        let tensors = vec![
            (
                "a.weight".to_string(),
                Tensor::from_slice(&[1.0f32, 2.0, 3.0]).view([3, 1]),
            ),
            ("b.steps".to_string(), Tensor::from_slice(&[7i64])),
        ];
        save(&path, &state, &tensors).unwrap();
        let back = load(&path).unwrap();
        assert_eq!(back.state, state);
        let a = back.tensor("a.weight").unwrap();
        assert_eq!(a.size(), vec![3, 1]);
        assert_eq!(
            Vec::<f32>::try_from(a.flatten(0, -1)).unwrap(),
            vec![1.0, 2.0, 3.0]
        );
        assert_eq!(back.tensor("b.steps").unwrap().int64_value(&[0]), 7);

        let bytes = std::fs::read(&path).unwrap();
        std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
        let e = load(&path).unwrap_err().to_string();
        assert!(
            e.contains("truncated") && e.contains(CHECKPOINT_FILE),
            "{e}"
        );
        let mut flipped = bytes.clone();
        let n = flipped.len();
        flipped[n - 10] ^= 1;
        std::fs::write(&path, &flipped).unwrap();
        let e = load(&path).unwrap_err().to_string();
        assert!(e.contains("corrupt"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
