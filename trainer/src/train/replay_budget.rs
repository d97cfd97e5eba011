//! How much memory a run's replay takes, computed once when the run opens: its capacity, the
//! part this run fills, and the check that the fill fits in the memory the machine has.

use crate::config::Config;
use crate::obs_shape::ObsShape;
use crate::replay::Replay;
use crate::train::error::TrainError;

/// The replay's memory: bytes per slot, capacity, and the slots this run fills.
#[derive(Debug, Clone, Copy)]
pub struct ReplayBudget {
    bytes_per_slot: usize,
    capacity: usize,
    fill: u64,
}

impl ReplayBudget {
    /// The budget of `config`'s replay for observations of `layout`.
    pub fn new(config: &Config, layout: ObsShape, action_dim: usize) -> Self {
        // A run never stores more transitions than it takes steps (plus an episode's slack).
        let fill = (config.replay_capacity as u64).min(config.train_steps() + 1000);
        ReplayBudget {
            bytes_per_slot: Replay::bytes_per_slot(layout, action_dim),
            capacity: config.replay_capacity,
            fill,
        }
    }

    /// Bytes the transitions this run stores take.
    pub fn fill_bytes(&self) -> u64 {
        self.fill * self.bytes_per_slot as u64
    }

    /// Refuses a replay whose fill would take more than 90 % of the memory available now,
    /// before anything is allocated, with the capacity that would fit.
    pub fn check_fits(&self, available_bytes: Option<u64>) -> Result<(), TrainError> {
        let Some(available) = available_bytes else {
            return Ok(());
        };
        if self.fill_bytes() as f64 > 0.9 * available as f64 {
            return Err(TrainError::ReplayTooLarge {
                needed_gb: self.fill_bytes() as f64 / 1e9,
                available_gb: available as f64 / 1e9,
                transitions: self.fill,
                bytes_per: self.bytes_per_slot,
                suggest: (0.7 * available as f64 / self.bytes_per_slot as f64) as u64,
            });
        }
        Ok(())
    }

    /// `replay capacity C × B B = X GB (this run fills Y GB)`, for the run's first lines.
    pub fn describe(&self, restored: bool) -> String {
        format!(
            "replay capacity {} × {} B = {:.2} GB (this run fills {:.2} GB{})",
            self.capacity,
            self.bytes_per_slot,
            self.capacity as f64 * self.bytes_per_slot as f64 / 1e9,
            self.fill_bytes() as f64 / 1e9,
            if restored {
                ", restored from replay.d3rq"
            } else {
                ""
            }
        )
    }
}

/// Bytes of memory the kernel says are available.
pub fn mem_available() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn budget(capacity: usize, frames: u64) -> ReplayBudget {
        let mut config = Config::resolve(&crate::config::UserLayers::default()).unwrap();
        config.replay_capacity = capacity;
        config.train_frames = frames;
        config.action_repeat = 2;
        let layout = ObsShape::Pixels {
            stack: 3,
            height: 84,
            width: 84,
        };
        ReplayBudget::new(&config, layout, 1)
    }

    #[test]
    fn a_run_fills_only_the_steps_it_takes() {
        let b = budget(1_000_000, 60_000);
        // 60k frames at action repeat 2 = 30k steps, + 1000 slack.
        assert_eq!(b.fill, 31_000);
        assert_eq!(b.fill_bytes(), 31_000 * b.bytes_per_slot as u64);
        assert_eq!(budget(10_000, 60_000).fill, 10_000);
    }

    #[test]
    fn a_fill_beyond_memory_is_refused_with_a_capacity_that_fits() {
        let b = budget(1_000_000, 60_000);
        assert!(b.check_fits(None).is_ok());
        assert!(b.check_fits(Some(b.fill_bytes() * 2)).is_ok());
        match b.check_fits(Some(b.fill_bytes())) {
            Err(TrainError::ReplayTooLarge { suggest, .. }) => {
                assert!(suggest < b.fill && suggest > 0, "{suggest}")
            }
            other => panic!("{other:?}"),
        }
    }
}
