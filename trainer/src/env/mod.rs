//! The environments the training loop drives: `acting::env` (the same for every actor, with
//! no libtorch) built from a run's config, and for distributed actors the pixel env in a child
//! process (`process.rs`).

use crate::obs_shape::ObsShape;

mod process;
pub use process::{ProcessPixelAgentEnv, ENV_WORKER_SUBCOMMAND};

pub use acting::env::{
    xml_dir, AgentEnv, EnvError, EnvSpec, EnvStep, HostObs, ObsKind, Picture, PixelAgentEnv,
    StateAgentEnv,
};

use crate::config::{Config, ObsMode};

/// The environment a run of `config` acts in.
pub fn env_spec(config: &Config) -> EnvSpec {
    EnvSpec {
        task: config.task.clone(),
        obs: match config.obs {
            ObsMode::Pixels => ObsKind::Pixels,
            ObsMode::State => ObsKind::State,
        },
        frame_stack: config.frame_stack,
        action_repeat: config.action_repeat,
    }
}

/// dmc's pixel options for `config` (frame stack, action repeat; dm_control's look).
fn pixel_options(config: &Config) -> dmc::PixelOptions {
    acting::env::pixel_options(&env_spec(config))
}

/// The observation a run of `config` takes on `env`'s task, known without a renderer (what
/// export builds a policy for).
pub fn obs_shape_of(config: &Config, env: &dmc::Env) -> ObsShape {
    match config.obs {
        ObsMode::Pixels => {
            let side = pixel_options(config).size as usize;
            ObsShape::Pixels {
                stack: config.frame_stack,
                height: side,
                width: side,
            }
        }
        ObsMode::State => ObsShape::State {
            dim: env.observation_spec().len,
        },
    }
}

/// The environment of a distributed actor: pixel envs in a child process when
/// `config.actor_processes` is set (each with its own renderer), else as [`make_env`] builds them.
pub fn make_actor_env(config: &Config) -> Result<Box<dyn AgentEnv>, EnvError> {
    if config.actor_processes && config.obs == ObsMode::Pixels {
        Ok(Box::new(ProcessPixelAgentEnv::spawn(config)?))
    } else {
        make_env(config, false)
    }
}

/// Builds the environment `config` asks for. `pictures` adds a renderer to state envs (for
/// evaluation GIFs). Pixel envs own a GL context: build them on the thread that steps them.
pub fn make_env(config: &Config, pictures: bool) -> Result<Box<dyn AgentEnv>, EnvError> {
    acting::env::make_env(&env_spec(config), pictures)
}
