//! Saving and loading the whole replay (`--save-replay`), as a [`container`](crate::container)
//! file: JSON metadata, then the raw little-endian arrays of the slots written so far (a run
//! that fills 30k of 1M slots writes 30k, not 21 GB of empty frames at every checkpoint).

use std::io::Write;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::Replay;
use crate::container::{self, ContainerError, PayloadReader, REPLAY};
use crate::fsio::WriteError;
use crate::obs_shape::ObsShape;

/// File name of the saved replay inside a run directory.
pub const REPLAY_FILE: &str = "replay.d3rq";

#[derive(Debug, Serialize, Deserialize)]
struct Meta {
    layout: ObsShape,
    action_dim: usize,
    capacity: usize,
    nstep: usize,
    discount: f32,
    head: usize,
    written: usize,
    episodes_added: u64,
    steps_added: u64,
    /// Slots whose arrays follow (the first `stored` of each array). Files written before this
    /// field existed hold every slot of the capacity.
    #[serde(default)]
    stored: Option<usize>,
}

fn write_f32s(w: &mut dyn Write, v: &[f32]) -> std::io::Result<()> {
    // Chunked so the byte copy stays small whatever the replay's size.
    for chunk in v.chunks(1 << 16) {
        let bytes: Vec<u8> = chunk.iter().flat_map(|x| x.to_le_bytes()).collect();
        w.write_all(&bytes)?;
    }
    Ok(())
}

fn read_f32s(r: &mut PayloadReader, v: &mut [f32]) -> Result<(), ContainerError> {
    let mut buf = vec![0u8; 4 << 16];
    for chunk in v.chunks_mut(1 << 16) {
        let bytes = &mut buf[..chunk.len() * 4];
        r.read_exact(bytes)?;
        for (x, b) in chunk.iter_mut().zip(bytes.chunks_exact(4)) {
            *x = f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
        }
    }
    Ok(())
}

impl Replay {
    /// Writes the replay to `path` atomically: the slots written so far (the ring fills from
    /// slot 0, so they are the first `written` of each array).
    pub fn save(&self, path: &Path) -> Result<(), WriteError> {
        self.write_file(path, Some(self.written))
    }

    /// Writes the first `stored` slots, or (`None`) every slot of the capacity without saying
    /// so, as files were written before `Meta::stored` existed.
    fn write_file(&self, path: &Path, stored: Option<usize>) -> Result<(), WriteError> {
        let n = stored.unwrap_or(self.capacity);
        let meta = Meta {
            layout: self.layout,
            action_dim: self.action_dim,
            capacity: self.capacity,
            nstep: self.nstep,
            discount: self.discount,
            head: self.head,
            written: self.written,
            episodes_added: self.episodes_added,
            steps_added: self.steps_added,
            stored,
        };
        let meta = serde_json::to_vec(&meta).map_err(|e| WriteError {
            path: path.to_path_buf(),
            source: std::io::Error::other(e),
        })?;
        container::write(path, REPLAY, |w| {
            w.write_all(&(meta.len() as u64).to_le_bytes())?;
            w.write_all(&meta)?;
            w.write_all(&self.frames[..n * self.frame_values()])?;
            write_f32s(w, &self.states[..n * self.state_values()])?;
            write_f32s(w, &self.actions[..n * self.action_dim])?;
            write_f32s(w, &self.rewards[..n])?;
            write_f32s(w, &self.discounts[..n])?;
            let ids: Vec<u8> = self.episode_of[..n]
                .iter()
                .flat_map(|x| x.to_le_bytes())
                .collect();
            w.write_all(&ids)?;
            let steps: Vec<u8> = self.step_of[..n]
                .iter()
                .flat_map(|x| x.to_le_bytes())
                .collect();
            w.write_all(&steps)
        })
    }

    /// Reads a replay saved by [`Replay::save`], checking it matches the run's `layout`,
    /// `action_dim` and `capacity` (the run's `replay_capacity`: the capacity in the file is
    /// allocated, so it must be the one the run's memory check approved, not whatever the file
    /// says).
    pub fn load(
        path: &Path,
        layout: ObsShape,
        action_dim: usize,
        capacity: usize,
    ) -> Result<Replay, ContainerError> {
        let mut r = PayloadReader::open(path, REPLAY)?;
        let mut len = [0u8; 8];
        r.read_exact(&mut len)?;
        let meta_len = u64::from_le_bytes(len);
        if meta_len > r.remaining() {
            return Err(r.payload_error(format!("metadata length {meta_len} exceeds the payload")));
        }
        let mut meta = vec![0u8; meta_len as usize];
        r.read_exact(&mut meta)?;
        let meta: Meta =
            serde_json::from_slice(&meta).map_err(|e| r.payload_error(format!("metadata: {e}")))?;
        let saved_layout = meta.layout;
        if saved_layout != layout || meta.action_dim != action_dim {
            return Err(r.payload_error(format!(
                "saved for observations {saved_layout:?} and {} actions, this run has {layout:?} and {action_dim}",
                meta.action_dim
            )));
        }
        if meta.capacity != capacity {
            return Err(r.payload_error(format!(
                "saved with a capacity of {} transitions, this run's replay_capacity is {capacity}: resume with the run's own config",
                meta.capacity
            )));
        }
        if meta.nstep == 0 || meta.nstep >= meta.capacity || !(0.0..=1.0).contains(&meta.discount) {
            return Err(r.payload_error(format!(
                "n-step {} or discount {} out of range (1 ≤ n < capacity, 0 ≤ discount ≤ 1)",
                meta.nstep, meta.discount
            )));
        }
        let n = meta.stored.unwrap_or(meta.capacity);
        if meta.head >= meta.capacity || meta.written > n || n > meta.capacity {
            return Err(r.payload_error("write position outside the capacity".into()));
        }
        // Check the claimed sizes against the file before allocating the capacity.
        let slot_bytes = Replay::bytes_per_slot(layout, action_dim) as u64;
        if (n as u64).saturating_mul(slot_bytes) > r.remaining() {
            return Err(r.payload_error(format!(
                "{n} slots of {slot_bytes} B do not fit in the rest of the file"
            )));
        }
        let mut replay = Replay::new(layout, action_dim, meta.capacity, meta.nstep, meta.discount);
        let (frame_values, state_values) = (replay.frame_values(), replay.state_values());
        r.read_exact(&mut replay.frames[..n * frame_values])?;
        read_f32s(&mut r, &mut replay.states[..n * state_values])?;
        read_f32s(&mut r, &mut replay.actions[..n * action_dim])?;
        read_f32s(&mut r, &mut replay.rewards[..n])?;
        read_f32s(&mut r, &mut replay.discounts[..n])?;
        let mut ids = vec![0u8; 8 * n];
        r.read_exact(&mut ids)?;
        for (x, b) in replay.episode_of.iter_mut().zip(ids.chunks_exact(8)) {
            let mut a = [0u8; 8];
            a.copy_from_slice(b);
            *x = u64::from_le_bytes(a);
        }
        let mut steps = vec![0u8; 4 * n];
        r.read_exact(&mut steps)?;
        for (x, b) in replay.step_of.iter_mut().zip(steps.chunks_exact(4)) {
            *x = u32::from_le_bytes([b[0], b[1], b[2], b[3]]);
        }
        replay.head = meta.head;
        replay.written = meta.written;
        replay.episodes_added = meta.episodes_added;
        replay.steps_added = meta.steps_added;
        r.finish()?;
        Ok(replay)
    }
}

impl Replay {
    /// u8 frame values per slot (0 for state replays).
    fn frame_values(&self) -> usize {
        match self.layout {
            ObsShape::Pixels { .. } => self.layout.frame_len(),
            ObsShape::State { .. } => 0,
        }
    }

    /// f32 state values per slot (0 for pixel replays).
    fn state_values(&self) -> usize {
        match self.layout {
            ObsShape::State { dim } => dim,
            ObsShape::Pixels { .. } => 0,
        }
    }
}

#[cfg(test)]
impl Replay {
    /// Writes the file as d3rq wrote it before only the written slots were saved.
    pub(crate) fn save_every_slot(&self, path: &Path) -> Result<(), WriteError> {
        self.write_file(path, None)
    }
}
