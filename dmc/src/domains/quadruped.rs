//! quadruped: walk, run (dm_control/suite/quadruped.py, task `Move`).
//!
//! A four-legged body (free root, 16 leg hinges, 12 filtered position actuators) rewarded
//! for moving forward, in its own frame, at a desired speed while upright. The model is
//! built in code from `quadruped.xml` on a 10 m (walk) or 100 m (run) floor
//! ([`crate::models::quadruped`]).

use mujoco::sys::{mjtJoint_, mjtSensor_};
use mujoco::Model;

use crate::error::{Error, Result};
use crate::models::SuiteModel;
use crate::observation::ObsWriter;
use crate::physics::Physics;
use crate::randomizers::norm;
use crate::rewards::{tolerance, Sigmoid};
use crate::rng::RandomState;
use crate::task::{Domain, ModelSource, Task, TaskDef};

/// Seconds per control step (`_CONTROL_TIMESTEP`).
const CONTROL_TIMESTEP: f64 = 0.02;
/// Episode length in seconds (`_DEFAULT_TIME_LIMIT`).
const TIME_LIMIT: f64 = 20.0;
/// Forward speeds (m/s) above which the move reward is 1.
const WALK_SPEED: f64 = 0.5;
const RUN_SPEED: f64 = 5.0;
/// `_find_non_contacting_height` lifts the body in 1 cm steps.
const HEIGHT_STEP: f64 = 0.01;
/// dm_control lifts without a limit. The body is about a metre across, so a height of
/// 10 m that still touches something means a broken model: give up rather than loop.
const MAX_HEIGHT_TRIES: usize = 1000;

const OBSERVATIONS: &[(&str, &[usize])] = &[
    ("egocentric_state", &[44]),
    ("torso_velocity", &[3]),
    ("torso_upright", &[]),
    ("imu", &[6]),
    ("force_torque", &[24]),
];

/// What the quadruped tasks share (each builds its own floor: walk's and run's models differ).
const DOMAIN: Domain = Domain {
    name: "quadruped",
    model: ModelSource {
        file: "quadruped_walk.xml",
        build: Some(|dir| Ok(SuiteModel::QuadrupedWalk.xml(dir)?)),
    },
    control_timestep: Some(CONTROL_TIMESTEP),
    time_limit: TIME_LIMIT,
    observations: OBSERVATIONS,
    pixel_camera: 2,
};

/// The quadruped tasks.
pub const TASKS: &[TaskDef] = &[
    DOMAIN.task("walk", |m| Move::boxed(m, "quadruped_walk", WALK_SPEED)),
    DOMAIN
        .task("run", |m| Move::boxed(m, "quadruped_run", RUN_SPEED))
        .with_model(ModelSource {
            file: "quadruped_run.xml",
            build: Some(|dir| Ok(SuiteModel::QuadrupedRun.xml(dir)?)),
        }),
];

struct Move {
    name: &'static str,
    desired_speed: f64,
    torso: usize,
    /// qpos address of the free joint `root` (position, then quaternion).
    root_qposadr: usize,
    velocimeter: usize,
    /// (qpos, qvel) addresses of the hinge joints, in joint-id order.
    hinges: Vec<(usize, usize)>,
    /// Accelerometer and gyro sensors, in sensor-id order (dm_control's `imu`).
    imu: Vec<usize>,
    /// Force and torque sensors, in sensor-id order (dm_control's `force_torque`).
    force_torque: Vec<usize>,
}

impl Move {
    fn boxed(m: &Model, name: &'static str, desired_speed: f64) -> Result<Box<dyn Task>> {
        let hinge = mjtJoint_::mjJNT_HINGE as i32;
        let hinges = (0..m.njnt())
            .filter(|&j| m.jnt_type()[j] == hinge)
            .map(|j| (m.jnt_qposadr()[j] as usize, m.jnt_dofadr()[j] as usize))
            .collect();
        let sensors_of = |types: &[mjtSensor_]| -> Vec<usize> {
            (0..m.nsensor())
                .filter(|&s| types.iter().any(|&t| m.sensor_type()[s] == t as i32))
                .collect()
        };
        let root = m.joint_id("root")?;
        Ok(Box::new(Move {
            name,
            desired_speed,
            torso: m.body_id("torso")?,
            root_qposadr: m.jnt_qposadr()[root] as usize,
            velocimeter: m.sensor_id("velocimeter")?,
            hinges,
            imu: sensors_of(&[mjtSensor_::mjSENS_GYRO, mjtSensor_::mjSENS_ACCELEROMETER]),
            force_torque: sensors_of(&[mjtSensor_::mjSENS_FORCE, mjtSensor_::mjSENS_TORQUE]),
        }))
    }

    fn torso_upright(&self, p: &Physics) -> f64 {
        p.body_xmat(self.torso)[8]
    }

    /// `_find_non_contacting_height` at x = y = 0: from z = 0, each try a full
    /// `reset_context` (`mj_resetData` + forward, pose, forward), until no contacts.
    /// z accumulates `+= 0.01` as a float, as dm_control does.
    fn find_non_contacting_height(&self, p: &mut Physics, orientation: &[f64; 4]) -> Result<()> {
        let adr = self.root_qposadr;
        let mut z = 0.0;
        for _ in 0..MAX_HEIGHT_TRIES {
            // dm_control ignores a PhysicsError (warnings, e.g. a full contact buffer)
            // here; ours report warnings only from `step`, so nothing to ignore.
            p.reset()?;
            let qpos = p.data_mut().qpos_mut();
            qpos[adr..adr + 3].copy_from_slice(&[0.0, 0.0, z]);
            qpos[adr + 3..adr + 7].copy_from_slice(orientation);
            p.after_reset()?;
            z += HEIGHT_STEP;
            if p.ncon() == 0 {
                return Ok(());
            }
        }
        Err(Error::Reset {
            task: self.name.into(),
            reason: format!(
                "no contact-free height found up to z = {z:.2} m (orientation {orientation:?})"
            ),
        })
    }
}

impl Task for Move {
    fn initialize_episode(&mut self, p: &mut Physics, rng: &mut RandomState) -> Result<()> {
        let mut orientation = [0.0; 4];
        for q in orientation.iter_mut() {
            *q = rng.randn();
        }
        let n = norm(&orientation);
        for q in orientation.iter_mut() {
            *q /= n;
        }
        self.find_non_contacting_height(p, &orientation)
    }

    fn observe(&self, p: &Physics, out: &mut ObsWriter) {
        let d = p.data();
        for &(qposadr, _) in &self.hinges {
            out.put(d.qpos()[qposadr]);
        }
        for &(_, dofadr) in &self.hinges {
            out.put(d.qvel()[dofadr]);
        }
        out.put_all(d.act());
        out.put_all(p.sensor(self.velocimeter));
        out.put(self.torso_upright(p));
        for &s in &self.imu {
            out.put_all(p.sensor(s));
        }
        for &s in &self.force_torque {
            for &v in p.sensor(s) {
                out.put(v.asinh());
            }
        }
    }

    fn reward(&self, p: &Physics) -> f64 {
        // _upright_reward(deviation_angle=0): cos 0° = 1.
        let upright = tolerance(
            self.torso_upright(p),
            (1.0, f64::INFINITY),
            2.0,
            Sigmoid::Linear,
            0.0,
        );
        let forward_velocity = p.sensor(self.velocimeter)[0];
        let speed = self.desired_speed;
        let move_reward = tolerance(
            forward_velocity,
            (speed, f64::INFINITY),
            speed,
            Sigmoid::Linear,
            0.5,
        );
        upright * move_reward
    }
}
