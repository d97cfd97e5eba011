//! ball_in_cup: catch (dm_control/suite/ball_in_cup.py).
//!
//! A cup on two actuated slides, with a ball tied to it by a string (a spatial tendon of
//! length at most 0.3). qpos is [cup_x, cup_z, ball_x, ball_z]. The reward is an
//! indicator of the ball being inside the cup's target box.

use mujoco::Model;

use crate::error::{Error, Result};
use crate::observation::ObsWriter;
use crate::physics::Physics;
use crate::rng::RandomState;
use crate::task::{ModelSource, Task, TaskDef};

/// Seconds per control step (ten physics steps of MuJoCo's default 0.002 s).
const CONTROL_TIMESTEP: f64 = 0.02;
/// dm_control resamples the ball's position `while` it penetrates the cup, without a
/// limit. A draw collides only when the ball lands in the cup's walls (a small part of
/// the sampled rectangle), so a thousand failures in a row mean a broken model; we stop
/// there with an error instead of looping forever.
const MAX_ATTEMPTS: usize = 1000;

/// The ball_in_cup tasks.
pub const TASKS: &[TaskDef] = &[TaskDef {
    domain: "ball_in_cup",
    task: "catch",
    model: ModelSource {
        file: "ball_in_cup.xml",
        build: None,
    },
    control_timestep: Some(CONTROL_TIMESTEP),
    time_limit: 20.0,
    observations: &[("position", &[4]), ("velocity", &[4])],
    pixel_camera: 0,
    make: BallInCup::boxed,
}];

struct BallInCup {
    ball_x: usize,
    ball_z: usize,
    ball_body: usize,
    ball_geom: usize,
    target: usize,
}

impl BallInCup {
    fn boxed(m: &Model) -> Result<Box<dyn Task>> {
        Ok(Box::new(BallInCup {
            ball_x: m.joint_id("ball_x")?,
            ball_z: m.joint_id("ball_z")?,
            ball_body: m.body_id("ball")?,
            ball_geom: m.geom_id("ball")?,
            target: m.site_id("target")?,
        }))
    }
}

impl Task for BallInCup {
    fn initialize_episode(&mut self, p: &mut Physics, rng: &mut RandomState) -> Result<()> {
        for _ in 0..MAX_ATTEMPTS {
            p.set_joint_qpos(self.ball_x, rng.uniform(-0.2, 0.2)?);
            p.set_joint_qpos(self.ball_z, rng.uniform(0.2, 0.5)?);
            p.after_reset()?;
            if p.ncon() == 0 {
                return Ok(());
            }
        }
        Err(Error::Reset {
            task: "ball_in_cup_catch".into(),
            reason: format!(
                "the ball still penetrates the cup after {MAX_ATTEMPTS} random placements"
            ),
        })
    }

    fn observe(&self, p: &Physics, out: &mut ObsWriter) {
        out.put_all(p.data().qpos());
        out.put_all(p.data().qvel());
    }

    /// 1 if the ball lies strictly inside the target box (shrunk by the ball's radius)
    /// in both x and z, else 0.
    fn reward(&self, p: &Physics) -> f64 {
        let (target, ball) = (p.site_xpos(self.target), p.body_xpos(self.ball_body));
        let m = p.model();
        let size = &m.site_size()[3 * self.target..3 * self.target + 3];
        let ball_radius = m.geom_size()[3 * self.ball_geom];
        let inside_x = (target[0] - ball[0]).abs() < size[0] - ball_radius;
        let inside_z = (target[2] - ball[2]).abs() < size[2] - ball_radius;
        if inside_x && inside_z {
            1.0
        } else {
            0.0
        }
    }
}
