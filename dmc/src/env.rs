//! [`Env`]: dm_control's `control.Environment` for one suite task — reset, step, time
//! limit, observation — on state vectors of `f64`.

use std::path::{Path, PathBuf};

use mujoco::Model;

use crate::error::{Error, Result};
use crate::observation::{ObsSpec, ObsWriter};
use crate::physics::Physics;
use crate::rng::RandomState;
use crate::task::{Task, TaskDef};

/// dm_control's step types.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StepType {
    /// The reset.
    First,
    /// A step inside the episode.
    Mid,
    /// The last step (the time limit: a truncation, discount 1).
    Last,
}

/// What `reset` and `step` return: dm_env's `TimeStep`, borrowing the observation.
#[derive(Debug, Clone, Copy)]
pub struct TimeStep<'a> {
    /// First, Mid or Last.
    pub step_type: StepType,
    /// `None` at reset.
    pub reward: Option<f64>,
    /// `None` at reset; 1.0 otherwise (no DMC task terminates early).
    pub discount: Option<f64>,
    /// The flat observation, entries in dict order (see [`Env::observation_spec`]).
    pub observation: &'a [f64],
}

impl TimeStep<'_> {
    /// Whether this is the episode's last step.
    pub fn last(&self) -> bool {
        self.step_type == StepType::Last
    }
}

/// Bounds of the action vector (the actuators' `ctrlrange`).
#[derive(Debug, Clone, PartialEq)]
pub struct ActionSpec {
    /// Lower bounds.
    pub minimum: Vec<f64>,
    /// Upper bounds.
    pub maximum: Vec<f64>,
}

impl ActionSpec {
    /// Number of action dimensions.
    pub fn len(&self) -> usize {
        self.minimum.len()
    }

    /// Whether the action is empty.
    pub fn is_empty(&self) -> bool {
        self.minimum.is_empty()
    }
}

/// The folder of our own DMC models: `$D3RQ_XML_DIR` if set, else the workspace's `xml/`.
pub fn default_xml_dir() -> PathBuf {
    match std::env::var_os("D3RQ_XML_DIR") {
        Some(dir) if !dir.is_empty() => PathBuf::from(dir),
        _ => PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../xml")),
    }
}

/// Loads the model of `def` from `xml_dir`: the file if the folder has it, otherwise
/// built from the folder's templates (for the models dm_control builds in code).
pub fn load_model(def: &TaskDef, xml_dir: &Path) -> Result<Model> {
    let file = xml_dir.join(def.model.file);
    if file.is_file() {
        return Ok(Model::from_xml_path(&file)?);
    }
    match def.model.build {
        Some(build) => {
            if !xml_dir.is_dir() {
                return Err(Error::ModelNotFound {
                    what: "folder".into(),
                    path: xml_dir.display().to_string(),
                });
            }
            let xml = build(xml_dir)?;
            Ok(Model::from_xml_str(&xml, xml_dir)?)
        }
        None => Err(Error::ModelNotFound {
            what: def.model.file.into(),
            path: file.display().to_string(),
        }),
    }
}

/// One DMC task as an environment with dm_control's exact semantics.
pub struct Env {
    def: &'static TaskDef,
    task: Box<dyn Task>,
    physics: Physics,
    rng: RandomState,
    spec: ObsSpec,
    action_spec: ActionSpec,
    observation: Vec<f64>,
    n_sub_steps: usize,
    step_limit: f64,
    step_count: u64,
    needs_reset: bool,
}

impl Env {
    /// The task `def` with our models (`xml_dir`: see [`default_xml_dir`]).
    pub fn new(def: &'static TaskDef, xml_dir: &Path) -> Result<Env> {
        let model = load_model(def, xml_dir)?;
        let task = (def.make)(&model)?;
        let physics = Physics::new(model)?;
        let m = physics.model();
        let nu = m.nu();
        let range = m.actuator_ctrlrange();
        let action_spec = ActionSpec {
            minimum: (0..nu).map(|i| range[2 * i]).collect(),
            maximum: (0..nu).map(|i| range[2 * i + 1]).collect(),
        };
        let timestep = m.timestep();
        let n_sub_steps = match def.control_timestep {
            None => 1,
            Some(control) => n_sub_steps(control, timestep, &def.name())?,
        };
        // dm_control: step_limit = time_limit / (timestep * n_sub_steps), compared as a float.
        let step_limit = def.time_limit / (timestep * n_sub_steps as f64);
        let spec = ObsSpec::new(def.observations);
        Ok(Env {
            def,
            task,
            physics,
            rng: RandomState::new(0),
            observation: vec![0.0; spec.len],
            spec,
            action_spec,
            n_sub_steps,
            step_limit,
            step_count: 0,
            needs_reset: true,
        })
    }

    /// The task's description.
    pub fn def(&self) -> &'static TaskDef {
        self.def
    }

    /// The suite name, e.g. "cartpole_swingup".
    pub fn name(&self) -> String {
        self.def.name()
    }

    /// Starts an episode. `Some(seed)` reseeds the task's generator exactly as
    /// `suite.load(..., task_kwargs={'random': seed})` does, so the first reset after it
    /// reproduces dm_control's initial state; `None` continues the generator, as
    /// dm_control's later episodes do.
    pub fn reset(&mut self, seed: Option<u32>) -> Result<TimeStep<'_>> {
        if let Some(seed) = seed {
            self.rng = RandomState::new(seed);
        }
        self.needs_reset = true;
        self.physics.reset()?;
        self.task
            .initialize_episode(&mut self.physics, &mut self.rng)?;
        self.physics.after_reset()?;
        self.step_count = 0;
        self.observe()?;
        self.needs_reset = false;
        Ok(TimeStep {
            step_type: StepType::First,
            reward: None,
            discount: None,
            observation: &self.observation,
        })
    }

    /// One control step: `ctrl = action` (unclipped; MuJoCo clamps), `n_sub_steps`
    /// physics steps, then reward and observation. An action of the wrong length or with
    /// non-finite values is refused and changes nothing. After the last step (or a
    /// physics error) the next call resets, as dm_control does.
    pub fn step(&mut self, action: &[f64]) -> Result<TimeStep<'_>> {
        self.check_action(action)?;
        if self.needs_reset {
            return self.reset(None);
        }
        self.task.before_step(action, &mut self.physics)?;
        if let Err(e) = self.physics.step(self.n_sub_steps) {
            self.needs_reset = true;
            return Err(e);
        }
        let reward = self.task.reward(&self.physics);
        self.observe()?;
        self.step_count += 1;
        let step_type = if self.step_count as f64 >= self.step_limit {
            self.needs_reset = true;
            StepType::Last
        } else {
            StepType::Mid
        };
        Ok(TimeStep {
            step_type,
            reward: Some(reward),
            discount: Some(1.0),
            observation: &self.observation,
        })
    }

    fn check_action(&self, action: &[f64]) -> Result<()> {
        if action.len() != self.action_spec.len() {
            return Err(Error::BadAction {
                task: self.name(),
                reason: format!(
                    "{} values given, the task has {} actuators",
                    action.len(),
                    self.action_spec.len()
                ),
            });
        }
        if let Some(i) = action.iter().position(|a| !a.is_finite()) {
            return Err(Error::BadAction {
                task: self.name(),
                reason: format!("action[{i}] is {}; actions must be finite", action[i]),
            });
        }
        Ok(())
    }

    fn observe(&mut self) -> Result<()> {
        let mut w = ObsWriter::new(&mut self.observation);
        self.task.observe(&self.physics, &mut w);
        let got = w.written();
        if got != self.spec.len {
            return Err(Error::ObservationSize {
                task: self.name(),
                got,
                expected: self.spec.len,
            });
        }
        Ok(())
    }

    /// The current flat observation.
    pub fn observation(&self) -> &[f64] {
        &self.observation
    }

    /// The layout of the observation.
    pub fn observation_spec(&self) -> &ObsSpec {
        &self.spec
    }

    /// The action bounds.
    pub fn action_spec(&self) -> &ActionSpec {
        &self.action_spec
    }

    /// The reward of the current state (what the last step returned).
    pub fn reward(&self) -> f64 {
        self.task.reward(&self.physics)
    }

    /// The simulation.
    pub fn physics(&self) -> &Physics {
        &self.physics
    }

    /// The simulation, mutable (e.g. to set a recorded state). Call
    /// [`Env::refresh_observation`] after changing it.
    pub fn physics_mut(&mut self) -> &mut Physics {
        &mut self.physics
    }

    /// Recomputes the observation from the current physics state.
    pub fn refresh_observation(&mut self) -> Result<&[f64]> {
        self.observe()?;
        Ok(&self.observation)
    }

    /// Physics steps per control step.
    pub fn n_sub_steps(&self) -> usize {
        self.n_sub_steps
    }

    /// Seconds per control step.
    pub fn control_timestep(&self) -> f64 {
        self.physics.model().timestep() * self.n_sub_steps as f64
    }

    /// Control steps per episode (1000 for every DMC task).
    pub fn step_limit(&self) -> u64 {
        self.step_limit.ceil() as u64
    }

    /// Control steps taken in this episode.
    pub fn step_count(&self) -> u64 {
        self.step_count
    }

    /// The task's generator (dm_control's `task.random`: initial states, targets).
    pub fn rng_mut(&mut self) -> &mut RandomState {
        &mut self.rng
    }
}

/// dm_control's `compute_n_steps`: the control timestep must be an integer multiple of
/// the physics timestep.
fn n_sub_steps(control: f64, physics: f64, task: &str) -> Result<usize> {
    let n = (control / physics).round();
    if n < 1.0 || ((control / physics) - n).abs() > 1e-8 {
        return Err(Error::Reset {
            task: task.into(),
            reason: format!(
                "control timestep {control} is not a multiple of the physics timestep {physics}"
            ),
        });
    }
    Ok(n as usize)
}
