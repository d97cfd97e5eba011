//! reacher: easy, hard (dm_control/suite/reacher.py).
//!
//! A two-link planar arm reaching for a target placed at random in the plane. The reward
//! is an indicator of the fingertip touching the target; the two tasks differ only in
//! the target's radius.

use mujoco::Model;

use crate::error::Result;
use crate::observation::ObsWriter;
use crate::physics::Physics;
use crate::randomizers::{norm, randomize_limited_and_rotational_joints};
use crate::rewards::tolerance_default;
use crate::rng::RandomState;
use crate::task::{Domain, ModelSource, Task, TaskDef};

/// Target radius of `easy` (the XML's own value).
const BIG_TARGET: f64 = 0.05;
/// Target radius of `hard`.
const SMALL_TARGET: f64 = 0.015;

/// What the reacher tasks share.
const DOMAIN: Domain = Domain {
    name: "reacher",
    model: ModelSource {
        file: "reacher.xml",
        build: None,
    },
    control_timestep: None,
    time_limit: 20.0,
    observations: &[("position", &[2]), ("to_target", &[2]), ("velocity", &[2])],
    pixel_camera: 0,
};

/// The reacher tasks.
pub const TASKS: &[TaskDef] = &[
    DOMAIN.task("easy", |m| Reacher::boxed(m, BIG_TARGET)),
    DOMAIN.task("hard", |m| Reacher::boxed(m, SMALL_TARGET)),
];

struct Reacher {
    target_size: f64,
    target: usize,
    finger: usize,
}

impl Reacher {
    fn boxed(m: &Model, target_size: f64) -> Result<Box<dyn Task>> {
        Ok(Box::new(Reacher {
            target_size,
            target: m.geom_id("target")?,
            finger: m.geom_id("finger")?,
        }))
    }

    /// World-plane vector from the finger to the target.
    fn finger_to_target(&self, p: &Physics) -> [f64; 2] {
        let (target, finger) = (p.geom_xpos(self.target), p.geom_xpos(self.finger));
        [target[0] - finger[0], target[1] - finger[1]]
    }
}

impl Task for Reacher {
    fn initialize_episode(&mut self, p: &mut Physics, rng: &mut RandomState) -> Result<()> {
        let target = self.target;
        p.model_mut()?.geom_size_mut()[3 * target] = self.target_size;
        randomize_limited_and_rotational_joints(p, rng)?;
        let angle = rng.uniform(0.0, 2.0 * std::f64::consts::PI)?;
        let radius = rng.uniform(0.05, 0.20)?;
        let pos = &mut p.model_mut()?.geom_pos_mut()[3 * target..3 * target + 2];
        pos[0] = radius * angle.sin();
        pos[1] = radius * angle.cos();
        Ok(())
    }

    fn observe(&self, p: &Physics, out: &mut ObsWriter) {
        out.put_all(p.data().qpos());
        out.put_all(&self.finger_to_target(p));
        out.put_all(p.data().qvel());
    }

    fn reward(&self, p: &Physics) -> f64 {
        let size = p.model().geom_size();
        let radii = size[3 * self.target] + size[3 * self.finger];
        tolerance_default(norm(&self.finger_to_target(p)), (0.0, radii), 0.0)
    }
}
