//! The DeepMind Control Suite, natively on MuJoCo 2.2: the same tasks, observations, rewards
//! and reset distributions for the same seed as dm_control.
//!
//! The models live in the workspace's `xml/` folder; the few that dm_control builds in code
//! are built by [`models`]. Seeding uses [`rng::RandomState`], a bit-exact port of numpy's
//! legacy generator, so `reset(seed)` reproduces `suite.load(..., task_kwargs={'random': seed})`.
#![warn(missing_docs)]

pub mod action;
pub mod domains;
pub mod env;
pub mod error;
pub mod models;
pub mod observation;
pub mod physics;
pub mod pixel_env;
pub mod randomizers;
pub mod rewards;
pub mod rng;
pub mod state_env;
pub mod suite;
pub mod task;
pub mod vec_env;
pub mod video;
pub mod worker;

pub use env::{ActionSpec, Env, StepType, TimeStep};
pub use error::{Error, Result};
pub use observation::{ObsSpec, ObsWriter};
pub use physics::Physics;
pub use pixel_env::{Look, PixelEnv, PixelOptions};
pub use state_env::{AgentStep, StateEnv};
pub use task::{Task, TaskDef};
pub use vec_env::{ProcessOptions, StepResult, VecPixelEnv};
