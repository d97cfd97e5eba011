//! walker: stand, walk, run (dm_control/suite/walker.py).
//!
//! A planar biped. Standing rewards torso height and uprightness; walking and running
//! scale that by the forward speed of the torso subtree.

use mujoco::Model;

use crate::error::Result;
use crate::observation::ObsWriter;
use crate::physics::Physics;
use crate::randomizers::randomize_limited_and_rotational_joints;
use crate::rewards::{tolerance, tolerance_default, Sigmoid};
use crate::rng::RandomState;
use crate::task::{Domain, ModelSource, Task, TaskDef};

const MODEL: ModelSource = ModelSource {
    file: "walker.xml",
    build: None,
};
const OBSERVATIONS: &[(&str, &[usize])] =
    &[("orientations", &[14]), ("height", &[]), ("velocity", &[9])];

/// Torso height (m) above which the standing term is 1.
const STAND_HEIGHT: f64 = 1.2;
/// Target speeds (m/s) of walk and run.
const WALK_SPEED: f64 = 1.0;
const RUN_SPEED: f64 = 8.0;

/// What the walker tasks share.
const DOMAIN: Domain = Domain {
    name: "walker",
    model: MODEL,
    control_timestep: Some(0.025),
    time_limit: 25.0,
    observations: OBSERVATIONS,
    pixel_camera: 0,
};

/// The walker tasks.
pub const TASKS: &[TaskDef] = &[
    DOMAIN.task("stand", |m| PlanarWalker::boxed(m, 0.0)),
    DOMAIN.task("walk", |m| PlanarWalker::boxed(m, WALK_SPEED)),
    DOMAIN.task("run", |m| PlanarWalker::boxed(m, RUN_SPEED)),
];

struct PlanarWalker {
    /// 0 for stand.
    move_speed: f64,
    torso: usize,
    torso_subtreelinvel: usize,
}

impl PlanarWalker {
    fn boxed(m: &Model, move_speed: f64) -> Result<Box<dyn Task>> {
        Ok(Box::new(PlanarWalker {
            move_speed,
            torso: m.body_id("torso")?,
            torso_subtreelinvel: m.sensor_id("torso_subtreelinvel")?,
        }))
    }

    fn torso_height(&self, p: &Physics) -> f64 {
        p.body_xpos(self.torso)[2]
    }

    fn torso_upright(&self, p: &Physics) -> f64 {
        p.body_xmat(self.torso)[8]
    }

    fn horizontal_velocity(&self, p: &Physics) -> f64 {
        p.sensor(self.torso_subtreelinvel)[0]
    }
}

impl Task for PlanarWalker {
    fn initialize_episode(&mut self, p: &mut Physics, rng: &mut RandomState) -> Result<()> {
        randomize_limited_and_rotational_joints(p, rng)
    }

    fn observe(&self, p: &Physics, out: &mut ObsWriter) {
        // xmat[1:, [xx, xz]] for every body but the world.
        for b in 1..p.model().nbody() {
            let r = p.body_xmat(b);
            out.put(r[0]);
            out.put(r[2]);
        }
        out.put(self.torso_height(p));
        out.put_all(p.data().qvel());
    }

    fn reward(&self, p: &Physics) -> f64 {
        let standing = tolerance_default(
            self.torso_height(p),
            (STAND_HEIGHT, f64::INFINITY),
            STAND_HEIGHT / 2.0,
        );
        let upright = (1.0 + self.torso_upright(p)) / 2.0;
        let stand_reward = (3.0 * standing + upright) / 4.0;
        if self.move_speed == 0.0 {
            return stand_reward;
        }
        let move_reward = tolerance(
            self.horizontal_velocity(p),
            (self.move_speed, f64::INFINITY),
            self.move_speed / 2.0,
            Sigmoid::Linear,
            0.5,
        );
        stand_reward * (5.0 * move_reward + 1.0) / 6.0
    }
}
