//! acrobot: swingup, swingup_sparse (dm_control/suite/acrobot.py).
//!
//! A two-link pendulum actuated only at the elbow. The reward measures how close the tip
//! of the lower arm is to a target site above the shoulder.

use mujoco::Model;

use crate::error::Result;
use crate::observation::ObsWriter;
use crate::physics::Physics;
use crate::randomizers::norm;
use crate::rewards::tolerance_default;
use crate::rng::RandomState;
use crate::task::{Domain, ModelSource, Task, TaskDef};

/// What the acrobot tasks share.
const DOMAIN: Domain = Domain {
    name: "acrobot",
    model: ModelSource {
        file: "acrobot.xml",
        build: None,
    },
    control_timestep: None,
    time_limit: 10.0,
    observations: &[("orientations", &[4]), ("velocity", &[2])],
    pixel_camera: 0,
};

/// The acrobot tasks.
pub const TASKS: &[TaskDef] = &[
    DOMAIN.task("swingup", |m| Balance::boxed(m, false)),
    DOMAIN.task("swingup_sparse", |m| Balance::boxed(m, true)),
];

struct Balance {
    sparse: bool,
    shoulder: usize,
    elbow: usize,
    upper_arm: usize,
    lower_arm: usize,
    target: usize,
    tip: usize,
}

impl Balance {
    fn boxed(m: &Model, sparse: bool) -> Result<Box<dyn Task>> {
        Ok(Box::new(Balance {
            sparse,
            shoulder: m.joint_id("shoulder")?,
            elbow: m.joint_id("elbow")?,
            upper_arm: m.body_id("upper_arm")?,
            lower_arm: m.body_id("lower_arm")?,
            target: m.site_id("target")?,
            tip: m.site_id("tip")?,
        }))
    }

    /// Distance from the tip to the target, in 3-D.
    fn to_target(&self, p: &Physics) -> f64 {
        let (target, tip) = (p.site_xpos(self.target), p.site_xpos(self.tip));
        norm(&[target[0] - tip[0], target[1] - tip[1], target[2] - tip[2]])
    }
}

impl Task for Balance {
    fn initialize_episode(&mut self, p: &mut Physics, rng: &mut RandomState) -> Result<()> {
        // One draw of size 2: shoulder first, then elbow.
        let angles = rng.uniform_n(-std::f64::consts::PI, std::f64::consts::PI, 2)?;
        p.set_joint_qpos(self.shoulder, angles[0]);
        p.set_joint_qpos(self.elbow, angles[1]);
        Ok(())
    }

    fn observe(&self, p: &Physics, out: &mut ObsWriter) {
        let (upper, lower) = (p.body_xmat(self.upper_arm), p.body_xmat(self.lower_arm));
        out.put(upper[2]); // xz
        out.put(lower[2]);
        out.put(upper[8]); // zz
        out.put(lower[8]);
        out.put_all(p.data().qvel());
    }

    fn reward(&self, p: &Physics) -> f64 {
        let target_radius = p.model().site_size()[3 * self.target];
        let margin = if self.sparse { 0.0 } else { 1.0 };
        tolerance_default(self.to_target(p), (0.0, target_radius), margin)
    }
}
