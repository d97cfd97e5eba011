//! The environments an actor drives, behind one small trait so the acting code does not care
//! whether it sees pixels or states: dmc's `PixelEnv` (stacked 84×84 frames, the newest frame
//! stored in the replay) and `StateEnv` (flat f32 vector, optionally rendered for GIFs).

use std::path::PathBuf;

use dmc::video::TaskCamera;
pub use runtime::ObsKind;

use crate::episode::ObsRef;
use crate::obs_shape::ObsShape;

/// One observation on the host, as a policy takes it.
#[derive(Debug, Clone, Copy)]
pub enum HostObs<'a> {
    /// `u8[C·H·W]`.
    Pixels(&'a [u8]),
    /// `f32[S]`.
    State(&'a [f32]),
}

/// Which environment to build: the task, what the agent observes, and the frame stack and
/// action repeat (a run's config decides them; a remote actor receives them from the learner).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EnvSpec {
    /// DMC task name, e.g. `cartpole_swingup`.
    pub task: String,
    /// Pixels or state.
    pub obs: ObsKind,
    /// Frames stacked into one pixel observation.
    pub frame_stack: usize,
    /// Physics steps per agent step (rewards summed).
    pub action_repeat: usize,
}

/// What one agent step gave.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnvStep {
    /// Reward summed over the action repeats.
    pub reward: f32,
    /// Discount multiplied over the repeats.
    pub discount: f32,
    /// The episode ended.
    pub last: bool,
}

/// Why an environment failed.
#[derive(Debug, thiserror::Error)]
pub enum EnvError {
    /// dmc failed (model, physics, rendering, bad action).
    #[error(transparent)]
    Dmc(#[from] dmc::Error),
}

impl EnvError {
    /// True for dm_control's `PhysicsError`: the episode cannot continue but a reset recovers.
    pub fn is_physics(&self) -> bool {
        matches!(self, EnvError::Dmc(dmc::Error::Physics { .. }))
    }
}

/// An RGB picture, rows top first.
#[derive(Debug, Clone, Copy)]
pub struct Picture<'a> {
    /// `width · height · 3` bytes.
    pub rgb: &'a [u8],
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
}

/// An environment as the agent sees it.
pub trait AgentEnv {
    /// Starts an episode; `Some(seed)` reseeds the task's generator, `None` continues it.
    fn reset(&mut self, seed: Option<u32>) -> Result<(), EnvError>;
    /// One agent step with `action` in [-1, 1].
    fn step(&mut self, action: &[f32]) -> Result<EnvStep, EnvError>;
    /// The agent's current observation (the whole stack, or the state).
    fn observation(&self) -> HostObs<'_>;
    /// What the replay stores of it (the newest frame, or the state).
    fn replay_obs(&self) -> ObsRef<'_>;
    /// An RGB picture of the current state (rows top first) for GIFs, if there is one.
    fn picture(&mut self) -> Result<Option<Picture<'_>>, EnvError>;
    /// Action dimension.
    fn action_dim(&self) -> usize;
    /// What one observation is (the networks' input; the replay stores its newest frame).
    fn obs_shape(&self) -> ObsShape;
}

/// dmc's pixel environment.
pub struct PixelAgentEnv {
    env: dmc::PixelEnv,
}

impl AgentEnv for PixelAgentEnv {
    fn reset(&mut self, seed: Option<u32>) -> Result<(), EnvError> {
        self.env.reset(seed)?;
        Ok(())
    }

    fn step(&mut self, action: &[f32]) -> Result<EnvStep, EnvError> {
        let s = self.env.step(action)?;
        Ok(EnvStep {
            reward: s.reward as f32,
            discount: s.discount as f32,
            last: s.last,
        })
    }

    fn observation(&self) -> HostObs<'_> {
        HostObs::Pixels(self.env.observation())
    }

    fn replay_obs(&self) -> ObsRef<'_> {
        ObsRef::Frame(self.env.newest_frame())
    }

    fn picture(&mut self) -> Result<Option<Picture<'_>>, EnvError> {
        let s = self.env.options().size;
        Ok(Some(Picture {
            rgb: self.env.newest_rgb(),
            width: s,
            height: s,
        }))
    }

    fn action_dim(&self) -> usize {
        self.env.action_len()
    }

    fn obs_shape(&self) -> ObsShape {
        let [_, h, w] = self.env.observation_shape();
        ObsShape::Pixels {
            stack: self.env.options().frame_stack,
            height: h,
            width: w,
        }
    }
}

/// dmc's state environment, with a renderer when pictures are wanted.
pub struct StateAgentEnv {
    env: dmc::StateEnv,
    /// dmc hands the observation out only as the step's borrow; this keeps a copy.
    obs: Vec<f32>,
    pictures: Option<TaskCamera>,
}

impl AgentEnv for StateAgentEnv {
    fn reset(&mut self, seed: Option<u32>) -> Result<(), EnvError> {
        let s = self.env.reset(seed)?;
        self.obs.copy_from_slice(s.observation);
        Ok(())
    }

    fn step(&mut self, action: &[f32]) -> Result<EnvStep, EnvError> {
        let s = self.env.step(action)?;
        self.obs.copy_from_slice(s.observation);
        Ok(EnvStep {
            reward: s.reward as f32,
            discount: s.discount as f32,
            last: s.last,
        })
    }

    fn observation(&self) -> HostObs<'_> {
        HostObs::State(&self.obs)
    }

    fn replay_obs(&self) -> ObsRef<'_> {
        ObsRef::State(&self.obs)
    }

    fn picture(&mut self) -> Result<Option<Picture<'_>>, EnvError> {
        match &mut self.pictures {
            None => Ok(None),
            Some(camera) => {
                let side = camera.side();
                let rgb = camera.render(self.env.env_mut().physics_mut())?;
                Ok(Some(Picture {
                    rgb,
                    width: side,
                    height: side,
                }))
            }
        }
    }

    fn action_dim(&self) -> usize {
        self.env.action_len()
    }

    fn obs_shape(&self) -> ObsShape {
        ObsShape::State {
            dim: self.env.observation_len(),
        }
    }
}

/// Where the task models are: `D3RQ_XML_DIR` or the workspace's `xml/`.
pub fn xml_dir() -> PathBuf {
    dmc::env::default_xml_dir()
}

/// dmc's pixel options for `spec` (frame stack, action repeat; dm_control's look).
pub fn pixel_options(spec: &EnvSpec) -> dmc::PixelOptions {
    dmc::PixelOptions {
        frame_stack: spec.frame_stack,
        action_repeat: spec.action_repeat,
        ..Default::default()
    }
}

/// Builds the environment `spec` asks for. `pictures` adds a renderer to state envs (for
/// evaluation GIFs). Pixel envs own a GL context: build them on the thread that steps them.
pub fn make_env(spec: &EnvSpec, pictures: bool) -> Result<Box<dyn AgentEnv>, EnvError> {
    let def = dmc::suite::get(&spec.task)?;
    let dir = xml_dir();
    Ok(match spec.obs {
        ObsKind::Pixels => Box::new(PixelAgentEnv {
            env: dmc::PixelEnv::new(def, &dir, pixel_options(spec))?,
        }),
        ObsKind::State => {
            let env = dmc::StateEnv::new(def, &dir, spec.action_repeat)?;
            let pictures = if pictures {
                Some(TaskCamera::new(env.env(), 84)?)
            } else {
                None
            };
            let obs = vec![0.0; env.observation_len()];
            Box::new(StateAgentEnv { env, obs, pictures })
        }
    })
}
