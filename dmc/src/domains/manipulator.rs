//! manipulator: bring_ball (dm_control/suite/manipulator.py, task `Bring` with
//! `use_peg=False, insert=False, fully_observable=True`).
//!
//! A planar arm with a two-fingered hand must bring a ball to a target. The model is built
//! in code from `manipulator.xml` without the peg, its target and both receptacles
//! ([`crate::models::manipulator_bring_ball`]). The target (a model body) moves at reset.

use std::f64::consts::PI;

use mujoco::Model;

use crate::error::{Error, Result};
use crate::models::SuiteModel;
use crate::observation::ObsWriter;
use crate::physics::Physics;
use crate::randomizers::norm;
use crate::rewards::tolerance_default;
use crate::rng::RandomState;
use crate::task::{ModelSource, Task, TaskDef};

/// Seconds per control step (`_CONTROL_TIMESTEP`).
const CONTROL_TIMESTEP: f64 = 0.01;
/// Episode length in seconds (`_TIME_LIMIT`).
const TIME_LIMIT: f64 = 10.0;
/// Distance (m) below which the ball counts as at the target (`_CLOSE`).
const CLOSE: f64 = 0.01;
/// Probabilities of the ball starting in the hand and at the target; otherwise it is
/// placed uniformly.
const P_IN_HAND: f64 = 0.1;
const P_IN_TARGET: f64 = 0.1;
/// `_ARM_JOINTS`, in the observation's order (not the model's: thumb comes first there).
const ARM_JOINTS: [&str; 8] = [
    "arm_root",
    "arm_shoulder",
    "arm_elbow",
    "arm_wrist",
    "finger",
    "fingertip",
    "thumb",
    "thumbtip",
];
/// Where `finger` and `thumb` sit in [`ARM_JOINTS`] (the hand is made symmetric).
const FINGER: usize = 4;
const THUMB: usize = 6;
/// `_TOUCH_SENSORS`.
const TOUCH_SENSORS: [&str; 5] = [
    "palm_touch",
    "finger_touch",
    "thumb_touch",
    "fingertip_touch",
    "thumbtip_touch",
];
/// The ball's joints in dm_control's `'xzy'` order.
const OBJECT_JOINTS: [&str; 3] = ["ball_x", "ball_z", "ball_y"];
/// dm_control retries without a limit. About half the tries are contact-free, so this
/// many failures means a broken model: give up rather than loop.
const MAX_TRIES: usize = 10_000;

const OBSERVATIONS: &[(&str, &[usize])] = &[
    ("arm_pos", &[8, 2]),
    ("arm_vel", &[8]),
    ("touch", &[5]),
    ("hand_pos", &[4]),
    ("object_pos", &[4]),
    ("object_vel", &[3]),
    ("target_pos", &[4]),
];

/// The manipulator tasks.
pub const TASKS: &[TaskDef] = &[TaskDef {
    domain: "manipulator",
    task: "bring_ball",
    model: ModelSource {
        file: "manipulator_bring_ball.xml",
        build: Some(|dir| Ok(SuiteModel::ManipulatorBringBall.xml(dir)?)),
    },
    control_timestep: Some(CONTROL_TIMESTEP),
    time_limit: TIME_LIMIT,
    observations: OBSERVATIONS,
    pixel_camera: 0,
    make: BringBall::boxed,
}];

/// The ids of `names`, looked up by `id`.
fn ids<const N: usize>(
    names: [&str; N],
    id: impl Fn(&str) -> mujoco::Result<usize>,
) -> Result<[usize; N]> {
    let mut out = [0; N];
    for (slot, name) in out.iter_mut().zip(names) {
        *slot = id(name)?;
    }
    Ok(out)
}

/// How the ball is placed at reset (`init_type`).
#[derive(Clone, Copy)]
enum ObjectInit {
    InHand,
    InTarget,
    Uniform,
}

struct BringBall {
    /// Joint ids of [`ARM_JOINTS`].
    arm: [usize; 8],
    /// Joint ids of [`OBJECT_JOINTS`].
    object: [usize; 3],
    /// Sensor ids of [`TOUCH_SENSORS`].
    touch: [usize; 5],
    hand: usize,
    ball: usize,
    target: usize,
    grasp_site: usize,
    ball_site: usize,
    target_site: usize,
}

impl BringBall {
    fn boxed(m: &Model) -> Result<Box<dyn Task>> {
        Ok(Box::new(BringBall {
            arm: ids(ARM_JOINTS, |n| m.joint_id(n))?,
            object: ids(OBJECT_JOINTS, |n| m.joint_id(n))?,
            touch: ids(TOUCH_SENSORS, |n| m.sensor_id(n))?,
            hand: m.body_id("hand")?,
            ball: m.body_id("ball")?,
            target: m.body_id("target_ball")?,
            grasp_site: m.site_id("grasp")?,
            ball_site: m.site_id("ball")?,
            target_site: m.site_id("target_ball")?,
        }))
    }

    /// `body_2d_pose`: [x, z, qw, qy] of body `id`.
    fn put_pose(p: &Physics, id: usize, out: &mut ObsWriter) {
        let pos = p.body_xpos(id);
        let quat = &p.data().xquat()[4 * id..4 * id + 4];
        out.put_all(&[pos[0], pos[2], quat[0], quat[2]]);
    }

    /// One try of dm_control's rejection loop: arm, target, ball; then a forward pass.
    /// Returns whether the configuration is contact-free.
    fn try_configuration(&self, p: &mut Physics, rng: &mut RandomState) -> Result<bool> {
        // Arm joint angles: U(range) for limited joints, U(-π, π) otherwise, one draw
        // of size 8 in _ARM_JOINTS order.
        let (mut lower, mut upper) = ([0.0; 8], [0.0; 8]);
        let m = p.model();
        for (k, &j) in self.arm.iter().enumerate() {
            let limited = m.jnt_limited()[j] != 0;
            lower[k] = if limited { m.jnt_range()[2 * j] } else { -PI };
            upper[k] = if limited {
                m.jnt_range()[2 * j + 1]
            } else {
                PI
            };
        }
        let angles = rng.uniform_each(&lower, &upper)?;
        for (&j, &angle) in self.arm.iter().zip(&angles) {
            p.set_joint_qpos(j, angle);
        }
        // Symmetrize the hand.
        p.set_joint_qpos(self.arm[FINGER], p.joint_qpos(self.arm[THUMB]));

        // The target.
        let target_x = rng.uniform(-0.4, 0.4)?;
        let target_z = rng.uniform(0.1, 0.4)?;
        let target_angle = rng.uniform(-PI, PI)?;
        let t = self.target;
        let m = p.model_mut()?;
        m.body_pos_mut()[3 * t] = target_x;
        m.body_pos_mut()[3 * t + 2] = target_z;
        m.body_quat_mut()[4 * t] = (target_angle / 2.0).cos();
        m.body_quat_mut()[4 * t + 2] = (target_angle / 2.0).sin();

        // The ball.
        let kinds = [
            ObjectInit::InHand,
            ObjectInit::InTarget,
            ObjectInit::Uniform,
        ];
        let probabilities = [P_IN_HAND, P_IN_TARGET, 1.0 - P_IN_HAND - P_IN_TARGET];
        let (object_x, object_z, object_angle) = match *rng.choice(&kinds, &probabilities)? {
            ObjectInit::InTarget => (target_x, target_z, target_angle),
            ObjectInit::InHand => {
                p.after_reset()?;
                let pos = p.site_xpos(self.grasp_site);
                let xmat = &p.data().site_xmat()[9 * self.grasp_site..9 * self.grasp_site + 9];
                // grasp_direction = site_xmat['grasp', ['xx', 'zx']].
                (pos[0], pos[2], PI - xmat[6].atan2(xmat[0]))
            }
            ObjectInit::Uniform => {
                let x = rng.uniform(-0.5, 0.5)?;
                let z = rng.uniform(0.0, 0.7)?;
                let angle = rng.uniform(0.0, 2.0 * PI)?;
                let vx = rng.uniform(-5.0, 5.0)?;
                let dof = p.model().jnt_dofadr()[self.object[0]] as usize;
                p.data_mut().qvel_mut()[dof] = vx;
                (x, z, angle)
            }
        };
        for (&j, v) in self.object.iter().zip([object_x, object_z, object_angle]) {
            p.set_joint_qpos(j, v);
        }

        p.after_reset()?;
        Ok(p.ncon() == 0)
    }
}

impl Task for BringBall {
    fn initialize_episode(&mut self, p: &mut Physics, rng: &mut RandomState) -> Result<()> {
        // As in dm_control, the state is not reset between tries: a ball velocity drawn
        // by a rejected "uniform" try stays when a later try places the ball otherwise.
        for _ in 0..MAX_TRIES {
            if self.try_configuration(p, rng)? {
                return Ok(());
            }
        }
        Err(Error::Reset {
            task: "manipulator_bring_ball".into(),
            reason: format!("no contact-free initial configuration in {MAX_TRIES} tries"),
        })
    }

    fn observe(&self, p: &Physics, out: &mut ObsWriter) {
        for &j in &self.arm {
            let q = p.joint_qpos(j);
            out.put(q.sin());
            out.put(q.cos());
        }
        for &j in &self.arm {
            out.put(p.joint_qvel(j));
        }
        for &s in &self.touch {
            for &v in p.sensor(s) {
                out.put(v.ln_1p());
            }
        }
        Self::put_pose(p, self.hand, out);
        Self::put_pose(p, self.ball, out);
        for &j in &self.object {
            out.put(p.joint_qvel(j));
        }
        Self::put_pose(p, self.target, out);
    }

    fn reward(&self, p: &Physics) -> f64 {
        let (ball, target) = (p.site_xpos(self.ball_site), p.site_xpos(self.target_site));
        let distance = norm(&[
            ball[0] - target[0],
            ball[1] - target[1],
            ball[2] - target[2],
        ]);
        tolerance_default(distance, (0.0, CLOSE), 2.0 * CLOSE)
    }
}
