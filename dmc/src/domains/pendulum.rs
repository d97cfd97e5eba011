//! pendulum: swingup (dm_control/suite/pendulum.py).
//!
//! A single hinged pole, started at a uniformly random angle; the reward is an indicator
//! of the pole being within 8° of upright.

use mujoco::Model;

use crate::error::Result;
use crate::observation::ObsWriter;
use crate::physics::Physics;
use crate::rewards::{tolerance, Sigmoid};
use crate::rng::RandomState;
use crate::task::{ModelSource, Task, TaskDef};

/// cos(8°): the pole counts as upright when its z axis is at least this vertical.
/// dm_control computes `np.cos(np.deg2rad(8))`; `to_radians` is the same `x·π/180`.
fn cosine_bound() -> f64 {
    8f64.to_radians().cos()
}

/// The pendulum tasks.
pub const TASKS: &[TaskDef] = &[TaskDef {
    domain: "pendulum",
    task: "swingup",
    model: ModelSource {
        file: "pendulum.xml",
        build: None,
    },
    control_timestep: None,
    time_limit: 20.0,
    observations: &[("orientation", &[2]), ("velocity", &[1])],
    pixel_camera: 0,
    make: SwingUp::boxed,
}];

struct SwingUp {
    hinge: usize,
    pole: usize,
}

impl SwingUp {
    fn boxed(m: &Model) -> Result<Box<dyn Task>> {
        Ok(Box::new(SwingUp {
            hinge: m.joint_id("hinge")?,
            pole: m.body_id("pole")?,
        }))
    }
}

impl Task for SwingUp {
    fn initialize_episode(&mut self, p: &mut Physics, rng: &mut RandomState) -> Result<()> {
        let angle = rng.uniform(-std::f64::consts::PI, std::f64::consts::PI)?;
        p.set_joint_qpos(self.hinge, angle);
        Ok(())
    }

    fn observe(&self, p: &Physics, out: &mut ObsWriter) {
        let r = p.body_xmat(self.pole);
        out.put(r[8]); // zz
        out.put(r[2]); // xz
        out.put(p.joint_qvel(self.hinge));
    }

    fn reward(&self, p: &Physics) -> f64 {
        let vertical = p.body_xmat(self.pole)[8];
        tolerance(vertical, (cosine_bound(), 1.0), 0.0, Sigmoid::Gaussian, 0.1)
    }
}
