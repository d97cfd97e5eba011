//! Evaluation beside training (`--actors N`, N > 1). At a due frame the learner hands a copy
//! of the policy's weights to a thread with its own environment (and renderer) and a CPU copy
//! of the policy, and goes on updating; the result is logged when it arrives, for the frame
//! whose weights it evaluated. Where the learner is fast (a GPU) an evaluation of 10 pixel
//! episodes takes as long as thousands of updates, so running it on the learner's thread
//! would stall training for that long at every evaluation.
//!
//! One evaluation is in flight at a time; the environment lives on the thread for the whole
//! run, so its episodes continue one seeded stream as the learner's evaluations did.

use std::sync::mpsc::{self, Receiver, Sender};
use std::thread::JoinHandle;

use tch::Device;

use crate::agent::{AgentSpec, HostWeights, Policy};
use crate::config::Config;
use crate::env::make_env;
use crate::train::error::TrainError;
use crate::train::eval::{evaluate, EvalPoint, EvalResult};

/// What the learner asks for: the weights at `point`.
struct Job {
    point: EvalPoint,
    weights: HostWeights,
    first_seed: Option<u32>,
}

/// A finished evaluation.
pub struct Finished {
    /// Where the run was when the weights were taken.
    pub point: EvalPoint,
    /// Its returns (and GIF frames).
    pub result: EvalResult,
}

/// The evaluation thread and the one job it may be running.
pub struct BackgroundEval {
    jobs: Option<Sender<Job>>,
    results: Receiver<Result<Finished, String>>,
    handle: Option<JoinHandle<()>>,
    in_flight: bool,
}

impl BackgroundEval {
    /// Starts the thread, which makes its environment from `config` (with GIF frames when
    /// `record`) and a CPU policy of `spec`.
    pub fn start(config: &Config, spec: AgentSpec, record: bool) -> Result<Self, TrainError> {
        let (jobs, job_rx) = mpsc::channel::<Job>();
        let (result_tx, results) = mpsc::channel();
        let config = config.clone();
        let handle = std::thread::Builder::new()
            .name("evaluation".into())
            .spawn(move || {
                // One intra-op thread, as the actors: the learner's pool keeps the rest.
                tch::set_num_threads(1);
                let setup = || -> Result<_, TrainError> {
                    Ok((make_env(&config, record)?, Policy::new(spec, Device::Cpu)))
                };
                let (mut env, mut policy) = match setup() {
                    Ok(v) => v,
                    Err(e) => {
                        let _ = result_tx.send(Err(e.to_string()));
                        return;
                    }
                };
                for job in job_rx {
                    let done = policy
                        .load_host_weights(&job.weights)
                        .map_err(TrainError::from)
                        .and_then(|()| {
                            evaluate(
                                &policy,
                                env.as_mut(),
                                config.eval_episodes,
                                job.first_seed,
                                record,
                            )
                        })
                        .map(|result| Finished {
                            point: job.point,
                            result,
                        })
                        .map_err(|e| e.to_string());
                    let failed = done.is_err();
                    if result_tx.send(done).is_err() || failed {
                        return;
                    }
                }
            })
            .map_err(|e| TrainError::Evaluation(format!("cannot start its thread: {e}")))?;
        Ok(BackgroundEval {
            jobs: Some(jobs),
            results,
            handle: Some(handle),
            in_flight: false,
        })
    }

    /// Whether an evaluation is running.
    pub fn in_flight(&self) -> bool {
        self.in_flight
    }

    /// Starts evaluating `weights` (the policy at `point`); one at a time.
    pub fn submit(
        &mut self,
        point: EvalPoint,
        weights: HostWeights,
        first_seed: Option<u32>,
    ) -> Result<(), TrainError> {
        if self.in_flight {
            return Err(TrainError::Evaluation(
                "an evaluation was started while another ran (a bug)".into(),
            ));
        }
        let job = Job {
            point,
            weights,
            first_seed,
        };
        self.jobs
            .as_ref()
            .and_then(|tx| tx.send(job).ok())
            .ok_or_else(|| self.failure())?;
        self.in_flight = true;
        Ok(())
    }

    /// The finished evaluation, if there is one (never blocks).
    pub fn poll(&mut self) -> Result<Option<Finished>, TrainError> {
        if !self.in_flight {
            return Ok(None);
        }
        match self.results.try_recv() {
            Ok(done) => self.take(done).map(Some),
            Err(mpsc::TryRecvError::Empty) => Ok(None),
            Err(mpsc::TryRecvError::Disconnected) => Err(self.failure()),
        }
    }

    /// Waits for the evaluation in flight, if any.
    pub fn wait(&mut self) -> Result<Option<Finished>, TrainError> {
        if !self.in_flight {
            return Ok(None);
        }
        let done = self.results.recv().map_err(|_| self.failure())?;
        self.take(done).map(Some)
    }

    fn take(&mut self, done: Result<Finished, String>) -> Result<Finished, TrainError> {
        self.in_flight = false;
        done.map_err(TrainError::Evaluation)
    }

    /// The error for a thread that is gone: the message it left, if any.
    fn failure(&self) -> TrainError {
        match self.results.try_recv() {
            Ok(Err(message)) => TrainError::Evaluation(message),
            _ => TrainError::Evaluation("the evaluation thread stopped".into()),
        }
    }

    /// Ends the thread (after the job it is running, if any) and waits for it.
    pub fn finish(self) {
        drop(self);
    }
}

impl Drop for BackgroundEval {
    fn drop(&mut self) {
        // Closing the job channel ends the thread once it is idle. It is waited for, on error
        // paths too (at most one evaluation): a process that exits while the thread renders
        // hangs in OSMesa's exit handler, which joins llvmpipe's threads mid-frame.
        self.jobs = None;
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::UserLayers;
    use crate::env::make_env;

    fn point(frame: u64) -> EvalPoint {
        EvalPoint {
            frame,
            step: frame / 2,
            episode: 0,
            updates: 0,
            stddev: 1.0,
            fps: 0.0,
        }
    }

    #[test]
    fn evaluates_weights_handed_over_one_at_a_time() {
        let config = Config::resolve(&UserLayers {
            sets: vec![
                "task=cartpole_balance".into(),
                "obs=state".into(),
                "hidden_dim=16".into(),
                "eval_episodes=2".into(),
            ],
            ..Default::default()
        })
        .unwrap();
        let probe = make_env(&config, false).unwrap();
        let spec = AgentSpec::from_config(&config, probe.obs_shape(), probe.action_dim());
        let policy = Policy::new(spec, Device::Cpu);
        let mut background = BackgroundEval::start(&config, spec, false).unwrap();
        assert!(background.poll().unwrap().is_none(), "nothing submitted");
        background
            .submit(point(100), policy.host_weights().unwrap(), Some(3))
            .unwrap();
        assert!(background.in_flight());
        let refused = background.submit(point(200), policy.host_weights().unwrap(), None);
        assert!(matches!(refused, Err(TrainError::Evaluation(_))));
        let done = background
            .wait()
            .unwrap()
            .expect("the evaluation in flight");
        assert_eq!(done.point, point(100));
        assert_eq!(done.result.returns.len(), 2);
        assert!(done.result.mean.is_finite());
        assert!(!background.in_flight());
        assert!(background.wait().unwrap().is_none());
        // The same weights from the same seed evaluate the same on the learner's thread.
        let mut env = make_env(&config, false).unwrap();
        let here = evaluate(&policy, env.as_mut(), 2, Some(3), false).unwrap();
        assert_eq!(here.returns, done.result.returns);
        background.finish();
    }
}
