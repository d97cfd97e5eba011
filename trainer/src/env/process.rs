//! A pixel environment stepped and rendered in a child process (dmc's `VecPixelEnv` process
//! backend with one env), for `--actors N` with `actor_processes = true`.
//!
//! Why: Mesa's llvmpipe rasterises all GL contexts of one process one at a time (see the
//! top-level README, "More workers"), so actor *threads* share one renderer. Each child has its
//! own; the actor thread keeps the policy and sends only actions and receives observations.

use crate::obs_shape::ObsShape;
use std::process::Command;

use crate::agent::HostObs;
use crate::config::Config;
use crate::replay::ObsRef;

use super::{pixel_options, xml_dir, AgentEnv, EnvError, EnvStep, Picture};

/// The hidden `trainer` subcommand that serves one env over stdin/stdout.
pub const ENV_WORKER_SUBCOMMAND: &str = "env-worker";

/// One pixel env in a child process.
pub struct ProcessPixelAgentEnv {
    env: dmc::VecPixelEnv,
    /// The stacked observation `u8[3·stack, size, size]`, oldest frame first.
    obs: Vec<u8>,
    stack: usize,
    size: usize,
    /// The newest frame as RGB rows (for pictures), converted on demand.
    rgb: Vec<u8>,
}

impl ProcessPixelAgentEnv {
    /// Starts the child: this executable's `env-worker` subcommand.
    pub fn spawn(config: &Config) -> Result<Self, EnvError> {
        let exe = std::env::current_exe().map_err(|e| dmc::Error::Worker {
            worker: format!("{} actor env", config.task),
            reason: format!("cannot find this executable to start the env process: {e}"),
        })?;
        let mut command = Command::new(exe);
        command.arg(ENV_WORKER_SUBCOMMAND);
        // llvmpipe starts one rasteriser thread per core in every process; with one process per
        // actor, share the cores among them instead (2 actors on 2 cores, seed phase: 233
        // frames/s with one thread each, 212 with llvmpipe's default). An explicit
        // LP_NUM_THREADS in the environment is respected.
        if std::env::var_os("LP_NUM_THREADS").is_none() {
            let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
            let per_actor = (cores / config.actors.max(1)).max(1);
            command.env("LP_NUM_THREADS", per_actor.to_string());
        }
        Self::spawn_with(config, command)
    }

    /// Starts the child with `command`: a program serving `dmc::worker::serve` on its stdin
    /// and stdout, such as `trainer env-worker` or `dmc worker`.
    pub fn spawn_with(config: &Config, command: Command) -> Result<Self, EnvError> {
        let def = dmc::suite::get(&config.task)?;
        let options = pixel_options(config);
        let size = options.size as usize;
        let process_options = dmc::ProcessOptions {
            reply_timeout: config.worker_timeout(),
            ..Default::default()
        };
        let env = dmc::VecPixelEnv::spawn_processes_with(
            def,
            &xml_dir(),
            options,
            1,
            command,
            process_options,
        )?;
        Ok(Self {
            obs: vec![0; env.observation_len()],
            env,
            stack: config.frame_stack,
            size,
            rgb: vec![0; size * size * 3],
        })
    }

    fn frame_len(&self) -> usize {
        3 * self.size * self.size
    }
}

impl AgentEnv for ProcessPixelAgentEnv {
    fn reset(&mut self, seed: Option<u32>) -> Result<(), EnvError> {
        let obs = self.env.reset(&[seed])?;
        self.obs.copy_from_slice(obs);
        Ok(())
    }

    fn step(&mut self, action: &[f32]) -> Result<EnvStep, EnvError> {
        let (obs, results) = self.env.step(action)?;
        self.obs.copy_from_slice(obs);
        let r = results[0];
        Ok(EnvStep {
            reward: r.reward as f32,
            discount: r.discount as f32,
            last: r.last,
        })
    }

    fn observation(&self) -> HostObs<'_> {
        HostObs::Pixels(&self.obs)
    }

    fn replay_obs(&self) -> ObsRef<'_> {
        // The newest frame is the last one of the stack, channels first as the replay keeps it.
        ObsRef::Frame(&self.obs[self.obs.len() - self.frame_len()..])
    }

    fn picture(&mut self) -> Result<Option<Picture<'_>>, EnvError> {
        // Channels first → RGB rows.
        let plane = self.size * self.size;
        let newest = &self.obs[self.obs.len() - self.frame_len()..];
        for (p, px) in self.rgb.chunks_exact_mut(3).enumerate() {
            for (c, v) in px.iter_mut().enumerate() {
                *v = newest[c * plane + p];
            }
        }
        Ok(Some(Picture {
            rgb: &self.rgb,
            width: self.size as u32,
            height: self.size as u32,
        }))
    }

    fn action_dim(&self) -> usize {
        self.env.action_len()
    }

    fn obs_shape(&self) -> ObsShape {
        ObsShape::Pixels {
            stack: self.stack,
            height: self.size,
            width: self.size,
        }
    }
}
