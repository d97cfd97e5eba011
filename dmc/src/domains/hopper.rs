//! hopper: stand, hop (dm_control/suite/hopper.py).
//!
//! A planar one-legged hopper. Both tasks need the torso's centre of mass between 0.6 m
//! and 2 m above the foot's; stand then rewards small controls, hop forward speed.

use mujoco::Model;

use crate::error::Result;
use crate::observation::ObsWriter;
use crate::physics::Physics;
use crate::randomizers::randomize_limited_and_rotational_joints;
use crate::rewards::{numpy_mean, tolerance, Sigmoid};
use crate::rng::RandomState;
use crate::task::{Domain, ModelSource, Task, TaskDef};

const MODEL: ModelSource = ModelSource {
    file: "hopper.xml",
    build: None,
};
const OBSERVATIONS: &[(&str, &[usize])] =
    &[("position", &[6]), ("velocity", &[7]), ("touch", &[2])];

/// Minimum torso height above the foot (m) that counts as standing.
const STAND_HEIGHT: f64 = 0.6;
/// Speed (m/s) above which the hop reward is 1.
const HOP_SPEED: f64 = 2.0;

/// What the hopper tasks share.
const DOMAIN: Domain = Domain {
    name: "hopper",
    model: MODEL,
    control_timestep: Some(0.02),
    time_limit: 20.0,
    observations: OBSERVATIONS,
    pixel_camera: 0,
};

/// The hopper tasks.
pub const TASKS: &[TaskDef] = &[
    DOMAIN.task("stand", |m| Hopper::boxed(m, false)),
    DOMAIN.task("hop", |m| Hopper::boxed(m, true)),
];

struct Hopper {
    hopping: bool,
    torso: usize,
    foot: usize,
    torso_subtreelinvel: usize,
    touch_toe: usize,
    touch_heel: usize,
}

impl Hopper {
    fn boxed(m: &Model, hopping: bool) -> Result<Box<dyn Task>> {
        Ok(Box::new(Hopper {
            hopping,
            torso: m.body_id("torso")?,
            foot: m.body_id("foot")?,
            torso_subtreelinvel: m.sensor_id("torso_subtreelinvel")?,
            touch_toe: m.sensor_id("touch_toe")?,
            touch_heel: m.sensor_id("touch_heel")?,
        }))
    }

    /// Height of the torso's centre of mass above the foot's.
    fn height(&self, p: &Physics) -> f64 {
        let xipos = p.data().xipos();
        xipos[3 * self.torso + 2] - xipos[3 * self.foot + 2]
    }

    fn speed(&self, p: &Physics) -> f64 {
        p.sensor(self.torso_subtreelinvel)[0]
    }
}

impl Task for Hopper {
    fn initialize_episode(&mut self, p: &mut Physics, rng: &mut RandomState) -> Result<()> {
        randomize_limited_and_rotational_joints(p, rng)
    }

    fn observe(&self, p: &Physics, out: &mut ObsWriter) {
        // Horizontal position is left out, for translational invariance.
        out.put_all(&p.data().qpos()[1..]);
        out.put_all(p.data().qvel());
        // Touch is an acceleration-stage sensor: after a step it holds the value of the
        // last substep, as in dm_control.
        out.put(p.sensor(self.touch_toe)[0].ln_1p());
        out.put(p.sensor(self.touch_heel)[0].ln_1p());
    }

    fn reward(&self, p: &Physics) -> f64 {
        let standing = tolerance(
            self.height(p),
            (STAND_HEIGHT, 2.0),
            0.0,
            Sigmoid::Gaussian,
            0.1,
        );
        if self.hopping {
            let hopping = tolerance(
                self.speed(p),
                (HOP_SPEED, f64::INFINITY),
                HOP_SPEED / 2.0,
                Sigmoid::Linear,
                0.5,
            );
            return standing * hopping;
        }
        let small: Vec<f64> = p
            .data()
            .ctrl()
            .iter()
            .map(|&u| tolerance(u, (0.0, 0.0), 1.0, Sigmoid::Quadratic, 0.0))
            .collect();
        let small_control = (numpy_mean(&small) + 4.0) / 5.0;
        standing * small_control
    }
}
