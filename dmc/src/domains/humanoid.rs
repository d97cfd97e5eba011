//! humanoid: stand, walk, run (dm_control/suite/humanoid.py, the non-"pure state"
//! observation).
//!
//! A 21-joint humanoid on a free root. Every task needs the head high, the torso upright
//! and small controls; stand also wants no horizontal motion, walk and run a speed.

use mujoco::Model;

use crate::error::{Error, Result};
use crate::observation::ObsWriter;
use crate::physics::Physics;
use crate::randomizers::{norm, randomize_limited_and_rotational_joints};
use crate::rewards::{numpy_mean, tolerance, tolerance_default, Sigmoid};
use crate::rng::RandomState;
use crate::task::{Domain, ModelSource, Task, TaskDef};

const MODEL: ModelSource = ModelSource {
    file: "humanoid.xml",
    build: None,
};
const OBSERVATIONS: &[(&str, &[usize])] = &[
    ("joint_angles", &[21]),
    ("head_height", &[]),
    ("extremities", &[12]),
    ("torso_vertical", &[3]),
    ("com_velocity", &[3]),
    ("velocity", &[27]),
];

/// Head height (m) above which the standing term is 1.
const STAND_HEIGHT: f64 = 1.4;
/// Target speeds (m/s) of walk and run.
const WALK_SPEED: f64 = 1.0;
const RUN_SPEED: f64 = 10.0;

/// dm_control retries the random pose until nothing touches, with no limit. A pose
/// without contacts comes within a few tries, so failing this many means a broken model.
const MAX_RESET_TRIES: usize = 10_000;

/// The bodies whose positions relative to the torso form `extremities`, in order.
const EXTREMITIES: [&str; 4] = ["left_hand", "left_foot", "right_hand", "right_foot"];

/// What the humanoid tasks share.
const DOMAIN: Domain = Domain {
    name: "humanoid",
    model: MODEL,
    control_timestep: Some(0.025),
    time_limit: 25.0,
    observations: OBSERVATIONS,
    pixel_camera: 0,
};

/// The humanoid tasks.
pub const TASKS: &[TaskDef] = &[
    DOMAIN.task("stand", |m| Humanoid::boxed(m, 0.0)),
    DOMAIN.task("walk", |m| Humanoid::boxed(m, WALK_SPEED)),
    DOMAIN.task("run", |m| Humanoid::boxed(m, RUN_SPEED)),
];

struct Humanoid {
    /// 0 for stand.
    move_speed: f64,
    torso: usize,
    head: usize,
    extremities: [usize; 4],
    torso_subtreelinvel: usize,
}

impl Humanoid {
    fn boxed(m: &Model, move_speed: f64) -> Result<Box<dyn Task>> {
        let mut extremities = [0; 4];
        for (id, name) in extremities.iter_mut().zip(EXTREMITIES) {
            *id = m.body_id(name)?;
        }
        Ok(Box::new(Humanoid {
            move_speed,
            torso: m.body_id("torso")?,
            head: m.body_id("head")?,
            extremities,
            torso_subtreelinvel: m.sensor_id("torso_subtreelinvel")?,
        }))
    }

    fn head_height(&self, p: &Physics) -> f64 {
        p.body_xpos(self.head)[2]
    }

    fn torso_upright(&self, p: &Physics) -> f64 {
        p.body_xmat(self.torso)[8]
    }

    /// The torso subtree's linear velocity, in the world frame.
    fn center_of_mass_velocity<'a>(&self, p: &'a Physics) -> &'a [f64] {
        p.sensor(self.torso_subtreelinvel)
    }
}

impl Task for Humanoid {
    fn initialize_episode(&mut self, p: &mut Physics, rng: &mut RandomState) -> Result<()> {
        // Find a collision-free random pose: each try is checked with a forward pass
        // without actuation (`after_reset`), on top of the previous try's state.
        for _ in 0..MAX_RESET_TRIES {
            randomize_limited_and_rotational_joints(p, rng)?;
            p.after_reset()?;
            if p.ncon() == 0 {
                return Ok(());
            }
        }
        Err(Error::Reset {
            task: "humanoid".into(),
            reason: format!(
                "no contact-free random pose in {MAX_RESET_TRIES} tries; check the model's \
                 collision geometry"
            ),
        })
    }

    fn observe(&self, p: &Physics, out: &mut ObsWriter) {
        let d = p.data();
        out.put_all(&d.qpos()[7..]);
        out.put(self.head_height(p));
        let r = p.body_xmat(self.torso);
        let torso = p.body_xpos(self.torso);
        for &limb in &self.extremities {
            let x = p.body_xpos(limb);
            let v = [x[0] - torso[0], x[1] - torso[1], x[2] - torso[2]];
            // numpy's v.dot(R): the limb offset in torso coordinates, summed in row order.
            for j in 0..3 {
                out.put(v[0] * r[j] + v[1] * r[3 + j] + v[2] * r[6 + j]);
            }
        }
        // [zx, zy, zz]: the world z axis in the torso frame.
        out.put_all(&r[6..9]);
        out.put_all(self.center_of_mass_velocity(p));
        out.put_all(d.qvel());
    }

    fn reward(&self, p: &Physics) -> f64 {
        let standing = tolerance_default(
            self.head_height(p),
            (STAND_HEIGHT, f64::INFINITY),
            STAND_HEIGHT / 4.0,
        );
        let upright = tolerance(
            self.torso_upright(p),
            (0.9, f64::INFINITY),
            1.9,
            Sigmoid::Linear,
            0.0,
        );
        let stand_reward = standing * upright;
        let small: Vec<f64> = p
            .data()
            .ctrl()
            .iter()
            .map(|&u| tolerance(u, (0.0, 0.0), 1.0, Sigmoid::Quadratic, 0.0))
            .collect();
        let small_control = (4.0 + numpy_mean(&small)) / 5.0;
        let com_velocity = self.center_of_mass_velocity(p);
        if self.move_speed == 0.0 {
            let dont_move = numpy_mean(&[
                tolerance_default(com_velocity[0], (0.0, 0.0), 2.0),
                tolerance_default(com_velocity[1], (0.0, 0.0), 2.0),
            ]);
            return small_control * stand_reward * dont_move;
        }
        let speed = norm(&com_velocity[..2]);
        let move_reward = tolerance(
            speed,
            (self.move_speed, f64::INFINITY),
            self.move_speed,
            Sigmoid::Linear,
            0.0,
        );
        let move_reward = (5.0 * move_reward + 1.0) / 6.0;
        small_control * stand_reward * move_reward
    }
}
