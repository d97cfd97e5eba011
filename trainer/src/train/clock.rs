//! A run's time: training wall time summed over resumes (checkpointed), the frames/s between
//! two evaluations, and the seconds spent evaluating, which training frames/s leaves out.

use std::time::Instant;

/// Wall time and the evaluation interval of a run.
#[derive(Debug)]
pub struct RunClock {
    started: Instant,
    /// Wall seconds of earlier lives of the run (from the checkpoint).
    wall_base: f64,
    last_eval_at: Instant,
    last_eval_frame: u64,
    eval_seconds: f64,
}

impl RunClock {
    /// Starts at frame `frame` with `wall_base` seconds already spent on the run.
    pub fn start(wall_base: f64, frame: u64) -> Self {
        let now = Instant::now();
        RunClock {
            started: now,
            wall_base,
            last_eval_at: now,
            last_eval_frame: frame,
            eval_seconds: 0.0,
        }
    }

    /// Training wall time so far, over resumes.
    pub fn wall(&self) -> f64 {
        self.wall_base + self.started.elapsed().as_secs_f64()
    }

    /// Frames/s since the previous evaluation (or the start), for an evaluation at `frame`
    /// that took `seconds`; the next interval starts now.
    pub fn eval_done(&mut self, frame: u64, seconds: f64) -> f64 {
        self.eval_seconds += seconds;
        let fps = (frame - self.last_eval_frame.min(frame)) as f64
            / self.last_eval_at.elapsed().as_secs_f64().max(1e-9);
        self.last_eval_at = Instant::now();
        self.last_eval_frame = frame;
        fps
    }

    /// Seconds spent evaluating since the last call.
    pub fn take_eval_seconds(&mut self) -> f64 {
        std::mem::take(&mut self.eval_seconds)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wall_time_continues_from_earlier_lives_and_evaluation_time_is_taken_once() {
        let mut clock = RunClock::start(100.0, 5000);
        assert!(clock.wall() >= 100.0);
        std::thread::sleep(std::time::Duration::from_millis(20));
        let fps = clock.eval_done(6000, 1.5);
        assert!(fps > 0.0 && fps <= 1000.0 / 0.02, "{fps}");
        assert_eq!(clock.eval_done(6000, 0.5), 0.0);
        assert_eq!(clock.take_eval_seconds(), 2.0);
        assert_eq!(clock.take_eval_seconds(), 0.0);
    }
}
