//! Evaluation (D3RQ.md: every 10k frames, 10 episodes, mean action), with a GIF of the first.

use dmc::video::GifRecorder;

use crate::agent::Policy;
use crate::env::AgentEnv;
use crate::train::error::TrainError;

/// Returns of one evaluation.
#[derive(Debug, Clone)]
pub struct EvalResult {
    /// Mean return.
    pub mean: f64,
    /// Standard deviation of the returns.
    pub std: f64,
    /// Mean episode length in agent steps.
    pub mean_length: f64,
    /// Every episode's return.
    pub returns: Vec<f64>,
    /// Episodes cut short by a physics error.
    pub physics_errors: usize,
    /// The first episode's frames, when recording was asked for.
    pub recording: Option<GifRecorder>,
}

/// Where the run was when an evaluation's weights were taken: what its `eval.csv` row says
/// besides the returns (which may arrive later, from an evaluation beside training).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EvalPoint {
    /// Frames so far.
    pub frame: u64,
    /// Agent steps so far.
    pub step: u64,
    /// Training episodes so far.
    pub episode: u64,
    /// Learner updates so far.
    pub updates: u64,
    /// Exploration σ at that step.
    pub stddev: f64,
    /// Training frames/s since the previous evaluation.
    pub fps: f64,
}

/// Runs `episodes` episodes with the mean action. The first reset uses `first_seed` (`None`
/// continues the env's generator). With `record`, the first episode's frames are returned.
pub fn evaluate(
    policy: &Policy,
    env: &mut dyn AgentEnv,
    episodes: usize,
    first_seed: Option<u32>,
    record: bool,
) -> Result<EvalResult, TrainError> {
    let mut recording = None;
    let mut returns = Vec::with_capacity(episodes);
    let mut lengths = Vec::with_capacity(episodes);
    let mut physics_errors = 0;
    for ep in 0..episodes {
        env.reset(if ep == 0 { first_seed } else { None })?;
        let mut recorder = None;
        if ep == 0 && record {
            if let Some(p) = env.picture()? {
                let mut r = GifRecorder::new(p.width, p.height, 0.04);
                r.push(p.rgb);
                recorder = Some(r);
            }
        }
        let (mut ret, mut len) = (0.0f64, 0usize);
        loop {
            let action = policy.act_mean_host(env.observation())?;
            let step = match env.step(&action) {
                Ok(s) => s,
                Err(e) if e.is_physics() => {
                    physics_errors += 1;
                    break;
                }
                Err(e) => return Err(e.into()),
            };
            ret += step.reward as f64;
            len += 1;
            if let Some(r) = &mut recorder {
                if let Some(p) = env.picture()? {
                    r.push(p.rgb);
                }
            }
            if step.last {
                break;
            }
        }
        if recorder.is_some() {
            recording = recorder;
        }
        returns.push(ret);
        lengths.push(len as f64);
    }
    let n = returns.len().max(1) as f64;
    let mean = returns.iter().sum::<f64>() / n;
    let std = (returns.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / n).sqrt();
    Ok(EvalResult {
        mean,
        std,
        mean_length: lengths.iter().sum::<f64>() / n,
        returns,
        physics_errors,
        recording,
    })
}
