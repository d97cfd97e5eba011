//! cheetah: run (dm_control/suite/cheetah.py).
//!
//! A planar two-legged runner. The reward is its forward speed (the torso subtree's
//! linear velocity), saturating at 10 m/s.

use mujoco::Model;

use crate::error::{Error, Result};
use crate::observation::ObsWriter;
use crate::physics::Physics;
use crate::rewards::{tolerance, Sigmoid};
use crate::rng::RandomState;
use crate::task::{ModelSource, Task, TaskDef};

const MODEL: ModelSource = ModelSource {
    file: "cheetah.xml",
    build: None,
};

/// Speed (m/s) above which the reward is 1.
const RUN_SPEED: f64 = 10.0;

/// Physics steps with zero control that let the model settle at reset.
const STABILISATION_STEPS: usize = 200;

/// The cheetah tasks.
pub const TASKS: &[TaskDef] = &[TaskDef {
    domain: "cheetah",
    task: "run",
    model: MODEL,
    control_timestep: None,
    time_limit: 10.0,
    observations: &[("position", &[8]), ("velocity", &[9])],
    pixel_camera: 0,
    make: Run::boxed,
}];

struct Run {
    /// Joints with limits (every joint has one dof here), in joint order.
    limited: Vec<usize>,
    torso_subtreelinvel: usize,
}

impl Run {
    fn boxed(m: &Model) -> Result<Box<dyn Task>> {
        // dm_control indexes qpos by joint id, which assumes one qpos per joint.
        if m.nq() != m.njnt() {
            return Err(Error::Reset {
                task: "cheetah_run".into(),
                reason: format!(
                    "the model has {} qpos for {} joints; cheetah needs one-dof joints",
                    m.nq(),
                    m.njnt()
                ),
            });
        }
        Ok(Box::new(Run {
            limited: (0..m.njnt()).filter(|&j| m.jnt_limited()[j] != 0).collect(),
            torso_subtreelinvel: m.sensor_id("torso_subtreelinvel")?,
        }))
    }

    fn speed(&self, p: &Physics) -> f64 {
        p.sensor(self.torso_subtreelinvel)[0]
    }
}

impl Task for Run {
    fn initialize_episode(&mut self, p: &mut Physics, rng: &mut RandomState) -> Result<()> {
        let m = p.model();
        let range = m.jnt_range();
        let lower: Vec<f64> = self.limited.iter().map(|&j| range[2 * j]).collect();
        let upper: Vec<f64> = self.limited.iter().map(|&j| range[2 * j + 1]).collect();
        // One vector draw: qpos[is_limited] = uniform(lower, upper).
        let values = rng.uniform_each(&lower, &upper)?;
        for (&j, v) in self.limited.iter().zip(values) {
            p.set_joint_qpos(j, v);
        }
        // Settle with ctrl = 0 (mj_resetData zeroed it). As in dm_control, the first
        // mj_step2 sees the kinematics of qpos0 from Physics.reset's forward pass.
        p.step(STABILISATION_STEPS)?;
        p.data_mut().set_time(0.0);
        Ok(())
    }

    fn observe(&self, p: &Physics, out: &mut ObsWriter) {
        // Horizontal position is left out, for translational invariance.
        out.put_all(&p.data().qpos()[1..]);
        out.put_all(p.data().qvel());
    }

    fn reward(&self, p: &Physics) -> f64 {
        tolerance(
            self.speed(p),
            (RUN_SPEED, f64::INFINITY),
            RUN_SPEED,
            Sigmoid::Linear,
            0.0,
        )
    }
}
