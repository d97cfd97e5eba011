//! The [`Task`] trait (dm_control's `base.Task`) and [`TaskDef`], the static description
//! of one suite task.

use mujoco::Model;

use crate::error::Result;
use crate::observation::ObsWriter;
use crate::physics::Physics;
use crate::rng::RandomState;

/// The behaviour of one task: its reset randomisation, observation and reward.
pub trait Task: Send {
    /// dm_control's `initialize_episode`: randomise the state (and model values) after
    /// `mj_resetData`. The env then runs a forward pass without actuation.
    fn initialize_episode(&mut self, physics: &mut Physics, rng: &mut RandomState) -> Result<()>;

    /// dm_control's `before_step`: writes the action into `ctrl` (unclipped).
    fn before_step(&mut self, action: &[f64], physics: &mut Physics) -> Result<()> {
        physics.set_control(action);
        Ok(())
    }

    /// Writes the observation entries in the order of [`TaskDef::observations`].
    fn observe(&self, physics: &Physics, out: &mut ObsWriter);

    /// The reward for the current state, in [0, 1].
    fn reward(&self, physics: &Physics) -> f64;
}

/// Where a task's model comes from.
#[derive(Debug, Clone, Copy)]
pub struct ModelSource {
    /// The file in a DMC XML folder: ours (`xml/`) or dm_control's official one.
    pub file: &'static str,
    /// For models dm_control builds in code (quadruped floor, swimmer bodies,
    /// manipulator ball variant): builds the XML string from our `xml/` folder. Used
    /// when `file` is not in the folder (our folder holds only the domain templates).
    pub build: Option<fn(&std::path::Path) -> Result<String>>,
}

/// Static description of a suite task.
pub struct TaskDef {
    /// dm_control's domain name, e.g. "cartpole".
    pub domain: &'static str,
    /// dm_control's task name, e.g. "swingup".
    pub task: &'static str,
    /// The model.
    pub model: ModelSource,
    /// Seconds per control step; `None` means one physics step.
    pub control_timestep: Option<f64>,
    /// Episode length in seconds.
    pub time_limit: f64,
    /// Observation entries in dict order: name and shape.
    pub observations: &'static [(&'static str, &'static [usize])],
    /// The camera pixel observations use (dm_control convention: 0; quadruped 2).
    pub pixel_camera: usize,
    /// Builds the task's behaviour for a loaded model (resolving ids once).
    pub make: fn(&Model) -> Result<Box<dyn Task>>,
}

/// What every task of a domain shares (dm_control's domain module); [`Domain::task`] makes
/// each task's [`TaskDef`], so a domain file lists its tasks as `DOMAIN.task(name, make)`.
#[derive(Debug, Clone, Copy)]
pub struct Domain {
    /// dm_control's domain name, e.g. "cartpole".
    pub name: &'static str,
    /// The model (a task may take another with [`TaskDef::with_model`]).
    pub model: ModelSource,
    /// Seconds per control step; `None` means one physics step.
    pub control_timestep: Option<f64>,
    /// Episode length in seconds.
    pub time_limit: f64,
    /// Observation entries (a task may have others: [`TaskDef::with_observations`]).
    pub observations: &'static [(&'static str, &'static [usize])],
    /// The camera pixel observations use.
    pub pixel_camera: usize,
}

impl Domain {
    /// The task `task` of this domain, built by `make`.
    pub const fn task(
        self,
        task: &'static str,
        make: fn(&Model) -> Result<Box<dyn Task>>,
    ) -> TaskDef {
        TaskDef {
            domain: self.name,
            task,
            model: self.model,
            control_timestep: self.control_timestep,
            time_limit: self.time_limit,
            observations: self.observations,
            pixel_camera: self.pixel_camera,
            make,
        }
    }
}

impl TaskDef {
    /// This task with its own observation entries.
    pub const fn with_observations(
        self,
        observations: &'static [(&'static str, &'static [usize])],
    ) -> TaskDef {
        TaskDef {
            observations,
            ..self
        }
    }

    /// This task with its own model.
    pub const fn with_model(self, model: ModelSource) -> TaskDef {
        TaskDef { model, ..self }
    }

    /// "domain_task", the suite's name for it.
    pub fn name(&self) -> String {
        format!("{}_{}", self.domain, self.task)
    }
}

impl std::fmt::Debug for TaskDef {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TaskDef")
            .field("name", &self.name())
            .finish()
    }
}
