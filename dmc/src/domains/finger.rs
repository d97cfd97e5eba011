//! finger: spin, turn_easy, turn_hard (dm_control/suite/finger.py).
//!
//! A planar two-link finger and a free-spinning body (the "spinner", on joint `hinge`).
//! Every observation comes from the model's sensors. Spin rewards spinning the body
//! fast; turn rewards bringing the spinner's tip into a target site placed at random on
//! the tip's circle.

use mujoco::Model;

use crate::error::{Error, Result};
use crate::observation::ObsWriter;
use crate::physics::Physics;
use crate::randomizers::{norm, randomize_limited_and_rotational_joints};
use crate::rng::RandomState;
use crate::task::{Domain, ModelSource, Task, TaskDef};

/// Seconds per control step (two physics steps of 0.01 s).
const CONTROL_TIMESTEP: f64 = 0.02;
/// Target radius of turn_easy.
const EASY_TARGET_SIZE: f64 = 0.07;
/// Target radius of turn_hard.
const HARD_TARGET_SIZE: f64 = 0.03;
/// Spin counts as spinning at a hinge velocity of at most −15 rad/s.
const SPIN_VELOCITY: f64 = 15.0;
/// dm_control's `_set_random_joint_angles` gives up after this many tries.
const MAX_ATTEMPTS: usize = 1000;

const SPIN_OBSERVATIONS: &[(&str, &[usize])] =
    &[("position", &[4]), ("velocity", &[3]), ("touch", &[2])];
const TURN_OBSERVATIONS: &[(&str, &[usize])] = &[
    ("position", &[4]),
    ("velocity", &[3]),
    ("touch", &[2]),
    ("target_position", &[2]),
    ("dist_to_target", &[]),
];

/// What the finger tasks share (spin observes less than the turn tasks).
const DOMAIN: Domain = Domain {
    name: "finger",
    model: ModelSource {
        file: "finger.xml",
        build: None,
    },
    control_timestep: Some(CONTROL_TIMESTEP),
    time_limit: 20.0,
    observations: TURN_OBSERVATIONS,
    pixel_camera: 0,
};

/// The finger tasks.
pub const TASKS: &[TaskDef] = &[
    DOMAIN
        .task("spin", |m| Finger::boxed(m, Kind::Spin))
        .with_observations(SPIN_OBSERVATIONS),
    DOMAIN.task("turn_easy", |m| {
        Finger::boxed(m, Kind::Turn(EASY_TARGET_SIZE))
    }),
    DOMAIN.task("turn_hard", |m| {
        Finger::boxed(m, Kind::Turn(HARD_TARGET_SIZE))
    }),
];

#[derive(Clone, Copy)]
enum Kind {
    Spin,
    /// Turn, with the target's radius.
    Turn(f64),
}

/// Sensor ids, resolved once.
struct Sensors {
    proximal: usize,
    distal: usize,
    proximal_velocity: usize,
    distal_velocity: usize,
    hinge_velocity: usize,
    tip: usize,
    target: usize,
    spinner: usize,
    touchtop: usize,
    touchbottom: usize,
}

struct Finger {
    kind: Kind,
    s: Sensors,
    hinge: usize,
    cap1: usize,
    target_site: usize,
    tip_site: usize,
}

impl Finger {
    fn boxed(m: &Model, kind: Kind) -> Result<Box<dyn Task>> {
        let s = Sensors {
            proximal: m.sensor_id("proximal")?,
            distal: m.sensor_id("distal")?,
            proximal_velocity: m.sensor_id("proximal_velocity")?,
            distal_velocity: m.sensor_id("distal_velocity")?,
            hinge_velocity: m.sensor_id("hinge_velocity")?,
            tip: m.sensor_id("tip")?,
            target: m.sensor_id("target")?,
            spinner: m.sensor_id("spinner")?,
            touchtop: m.sensor_id("touchtop")?,
            touchbottom: m.sensor_id("touchbottom")?,
        };
        Ok(Box::new(Finger {
            kind,
            s,
            hinge: m.joint_id("hinge")?,
            cap1: m.geom_id("cap1")?,
            target_site: m.site_id("target")?,
            tip_site: m.site_id("tip")?,
        }))
    }

    /// (x, z) of framepos sensor `id` relative to the spinner's frame origin.
    fn relative_to_spinner(&self, p: &Physics, id: usize) -> [f64; 2] {
        let (v, hinge) = (p.sensor(id), p.sensor(self.s.spinner));
        [v[0] - hinge[0], v[2] - hinge[2]]
    }

    fn tip_position(&self, p: &Physics) -> [f64; 2] {
        self.relative_to_spinner(p, self.s.tip)
    }

    fn target_position(&self, p: &Physics) -> [f64; 2] {
        self.relative_to_spinner(p, self.s.target)
    }

    /// Signed distance from the tip to the target's surface (negative inside).
    fn dist_to_target(&self, p: &Physics) -> f64 {
        let (target, tip) = (self.target_position(p), self.tip_position(p));
        let radius = p.model().site_size()[3 * self.target_site];
        norm(&[target[0] - tip[0], target[1] - tip[1]]) - radius
    }

    fn hinge_velocity(&self, p: &Physics) -> f64 {
        p.sensor(self.s.hinge_velocity)[0]
    }

    /// Spin's model writes: hides the target and tip sites, and lowers the spinner's
    /// damping from the XML's 0.5 to 0.03.
    fn prepare_spin(&self, p: &mut Physics) -> Result<()> {
        let dof = p.model().jnt_dofadr()[self.hinge] as usize;
        let m = p.model_mut()?;
        m.site_rgba_mut()[4 * self.target_site + 3] = 0.0;
        m.site_rgba_mut()[4 * self.tip_site + 3] = 0.0;
        m.dof_damping_mut()[dof] = 0.03;
        Ok(())
    }

    /// Turn's model writes: the target on the circle of radius `sum(geom_size[cap1])`
    /// around the hinge anchor, at an angle drawn U(−π, π), with the task's radius.
    fn prepare_turn(&self, p: &mut Physics, rng: &mut RandomState, radius: f64) -> Result<()> {
        let target_angle = rng.uniform(-std::f64::consts::PI, std::f64::consts::PI)?;
        let anchor = &p.data().xanchor()[3 * self.hinge..3 * self.hinge + 3];
        let (hinge_x, hinge_z) = (anchor[0], anchor[2]);
        let size = &p.model().geom_size()[3 * self.cap1..3 * self.cap1 + 3];
        let circle = size[0] + size[1] + size[2];
        let target = self.target_site;
        let m = p.model_mut()?;
        let pos = &mut m.site_pos_mut()[3 * target..3 * target + 3];
        pos[0] = hinge_x + circle * target_angle.sin();
        pos[2] = hinge_z + circle * target_angle.cos();
        m.site_size_mut()[3 * target] = radius;
        Ok(())
    }
}

/// dm_control's `_set_random_joint_angles`: randomise the joints, run the forward pass
/// of `after_reset`, and retry until no contacts remain.
fn set_random_joint_angles(p: &mut Physics, rng: &mut RandomState, task: &str) -> Result<()> {
    for _ in 0..MAX_ATTEMPTS {
        randomize_limited_and_rotational_joints(p, rng)?;
        p.after_reset()?;
        if p.ncon() == 0 {
            return Ok(());
        }
    }
    Err(Error::Reset {
        task: task.into(),
        reason: format!("could not find a collision-free state after {MAX_ATTEMPTS} attempts"),
    })
}

impl Task for Finger {
    fn initialize_episode(&mut self, p: &mut Physics, rng: &mut RandomState) -> Result<()> {
        let task = match self.kind {
            Kind::Spin => {
                self.prepare_spin(p)?;
                "finger_spin"
            }
            Kind::Turn(radius) => {
                self.prepare_turn(p, rng, radius)?;
                "finger_turn"
            }
        };
        set_random_joint_angles(p, rng, task)
    }

    fn observe(&self, p: &Physics, out: &mut ObsWriter) {
        let s = &self.s;
        out.put(p.sensor(s.proximal)[0]);
        out.put(p.sensor(s.distal)[0]);
        out.put_all(&self.tip_position(p));
        out.put(p.sensor(s.proximal_velocity)[0]);
        out.put(p.sensor(s.distal_velocity)[0]);
        out.put(self.hinge_velocity(p));
        out.put(p.sensor(s.touchtop)[0].ln_1p());
        out.put(p.sensor(s.touchbottom)[0].ln_1p());
        if let Kind::Turn(_) = self.kind {
            out.put_all(&self.target_position(p));
            out.put(self.dist_to_target(p));
        }
    }

    fn reward(&self, p: &Physics) -> f64 {
        let success = match self.kind {
            Kind::Spin => self.hinge_velocity(p) <= -SPIN_VELOCITY,
            Kind::Turn(_) => self.dist_to_target(p) <= 0.0,
        };
        if success {
            1.0
        } else {
            0.0
        }
    }
}
