//! swimmer: swimmer6, swimmer15 (dm_control/suite/swimmer.py).
//!
//! A chain of `n` links in a viscous fluid (planar root: slides x, y and hinge z) that
//! must bring its nose to a target. The model is built in code from `swimmer.xml`
//! ([`crate::models::swimmer`]); the target (and the light above it) is moved at reset.

use mujoco::Model;

use crate::error::Result;
use crate::models::SuiteModel;
use crate::observation::ObsWriter;
use crate::physics::Physics;
use crate::randomizers::{norm, randomize_limited_and_rotational_joints};
use crate::rewards::{tolerance, Sigmoid};
use crate::rng::RandomState;
use crate::task::{Domain, ModelSource, Task, TaskDef};

/// Seconds per control step (`_CONTROL_TIMESTEP`).
const CONTROL_TIMESTEP: f64 = 0.03;
/// Episode length in seconds (`_DEFAULT_TIME_LIMIT`).
const TIME_LIMIT: f64 = 30.0;
/// Probability that the target is drawn close to the origin.
const P_CLOSE_TARGET: f64 = 0.2;
/// Half-widths of the square the target is drawn from: close, and far.
const CLOSE_BOX: f64 = 0.3;
const FAR_BOX: f64 = 2.0;
/// Where the body velocity sensors start in `sensordata`: after nose_pos, target_pos,
/// head_xaxis and head_yaxis (3 values each).
const BODY_VELOCITIES_ADR: usize = 12;
/// Of each body's [velocimeter (3), gyro (3)] row: linear x, y and angular z.
const VX_VY_WZ: [usize; 3] = [0, 1, 5];

const OBSERVATIONS_6: &[(&str, &[usize])] = &[
    ("joints", &[5]),
    ("to_target", &[2]),
    ("body_velocities", &[18]),
];
const OBSERVATIONS_15: &[(&str, &[usize])] = &[
    ("joints", &[14]),
    ("to_target", &[2]),
    ("body_velocities", &[45]),
];

/// The swimmer tasks.
pub const TASKS: &[TaskDef] = &[
    DOMAIN.task("swimmer6", Swimmer::boxed),
    DOMAIN
        .task("swimmer15", Swimmer::boxed)
        .with_model(ModelSource {
            file: "swimmer15.xml",
            build: Some(|dir| Ok(SuiteModel::Swimmer15.xml(dir)?)),
        })
        .with_observations(OBSERVATIONS_15),
];

/// What the swimmer tasks share (swimmer15's model and observations are its own).
const DOMAIN: Domain = Domain {
    name: "swimmer",
    model: ModelSource {
        file: "swimmer6.xml",
        build: Some(|dir| Ok(SuiteModel::Swimmer6.xml(dir)?)),
    },
    control_timestep: Some(CONTROL_TIMESTEP),
    time_limit: TIME_LIMIT,
    observations: OBSERVATIONS_6,
    pixel_camera: 0,
};

struct Swimmer {
    head: usize,
    nose: usize,
    target: usize,
    target_light: usize,
}

impl Swimmer {
    fn boxed(m: &Model) -> Result<Box<dyn Task>> {
        Ok(Box::new(Swimmer {
            head: m.body_id("head")?,
            nose: m.geom_id("nose")?,
            target: m.geom_id("target")?,
            target_light: m.light_id("target_light")?,
        }))
    }

    /// `nose_to_target`: the nose-to-target vector in the head's frame, x and y
    /// (numpy's `v.dot(R)`, i.e. `Rᵀ·v`).
    fn nose_to_target(&self, p: &Physics) -> [f64; 2] {
        let (t, n) = (p.geom_xpos(self.target), p.geom_xpos(self.nose));
        let v = [t[0] - n[0], t[1] - n[1], t[2] - n[2]];
        let r = p.body_xmat(self.head);
        let column = |j: usize| v[0] * r[j] + v[1] * r[3 + j] + v[2] * r[6 + j];
        [column(0), column(1)]
    }
}

impl Task for Swimmer {
    fn initialize_episode(&mut self, p: &mut Physics, rng: &mut RandomState) -> Result<()> {
        randomize_limited_and_rotational_joints(p, rng)?;
        let close_target = rng.rand() < P_CLOSE_TARGET;
        let target_box = if close_target { CLOSE_BOX } else { FAR_BOX };
        let xy = rng.uniform_n(-target_box, target_box, 2)?;
        let (target, light) = (self.target, self.target_light);
        let m = p.model_mut()?;
        m.geom_pos_mut()[3 * target..3 * target + 2].copy_from_slice(&xy);
        m.light_pos_mut()[3 * light..3 * light + 2].copy_from_slice(&xy);
        Ok(())
    }

    fn observe(&self, p: &Physics, out: &mut ObsWriter) {
        out.put_all(&p.data().qpos()[3..]);
        out.put_all(&self.nose_to_target(p));
        let velocities = &p.data().sensordata()[BODY_VELOCITIES_ADR..];
        for row in velocities.chunks_exact(6) {
            for k in VX_VY_WZ {
                out.put(row[k]);
            }
        }
    }

    fn reward(&self, p: &Physics) -> f64 {
        let target_size = p.model().geom_size()[3 * self.target];
        let distance = norm(&self.nose_to_target(p));
        tolerance(
            distance,
            (0.0, target_size),
            5.0 * target_size,
            Sigmoid::LongTail,
            0.1,
        )
    }
}
