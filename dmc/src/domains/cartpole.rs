//! cartpole: balance, balance_sparse, swingup, swingup_sparse (dm_control/suite/cartpole.py).
//!
//! A cart on a rail with a hinged pole. x is the cart position, c = R_pole.zz the cosine
//! of the pole angle (1 upright).

use mujoco::Model;

use crate::error::Result;
use crate::observation::ObsWriter;
use crate::physics::Physics;
use crate::rewards::{tolerance, tolerance_default, Sigmoid};
use crate::rng::RandomState;
use crate::task::{Domain, ModelSource, Task, TaskDef};

const MODEL: ModelSource = ModelSource {
    file: "cartpole.xml",
    build: None,
};
const OBSERVATIONS: &[(&str, &[usize])] = &[("position", &[3]), ("velocity", &[2])];

/// What the cartpole tasks share.
const DOMAIN: Domain = Domain {
    name: "cartpole",
    model: MODEL,
    control_timestep: None,
    time_limit: 10.0,
    observations: OBSERVATIONS,
    pixel_camera: 0,
};

/// The cartpole tasks.
pub const TASKS: &[TaskDef] = &[
    DOMAIN.task("balance", |m| Balance::boxed(m, false, false)),
    DOMAIN.task("balance_sparse", |m| Balance::boxed(m, false, true)),
    DOMAIN.task("swingup", |m| Balance::boxed(m, true, false)),
    DOMAIN.task("swingup_sparse", |m| Balance::boxed(m, true, true)),
];

struct Balance {
    swing_up: bool,
    sparse: bool,
    slider: usize,
    hinge: usize,
    pole: usize,
}

impl Balance {
    fn boxed(m: &Model, swing_up: bool, sparse: bool) -> Result<Box<dyn Task>> {
        Ok(Box::new(Balance {
            swing_up,
            sparse,
            slider: m.joint_id("slider")?,
            hinge: m.joint_id("hinge_1")?,
            pole: m.body_id("pole_1")?,
        }))
    }

    fn cart_position(&self, p: &Physics) -> f64 {
        p.joint_qpos(self.slider)
    }

    fn pole_angle_cosine(&self, p: &Physics) -> f64 {
        p.body_xmat(self.pole)[8]
    }
}

impl Task for Balance {
    fn initialize_episode(&mut self, p: &mut Physics, rng: &mut RandomState) -> Result<()> {
        let nv = p.model().nv();
        if self.swing_up {
            p.set_joint_qpos(self.slider, 0.01 * rng.randn());
            p.set_joint_qpos(self.hinge, std::f64::consts::PI + 0.01 * rng.randn());
            // qpos[2:] = .1 * randn(nv - 2): no draws for one pole.
            let rest = rng.randn_n(nv.saturating_sub(2));
            for (q, r) in p.data_mut().qpos_mut()[2..].iter_mut().zip(rest) {
                *q = 0.1 * r;
            }
        } else {
            p.set_joint_qpos(self.slider, rng.uniform(-0.1, 0.1)?);
            let rest = rng.uniform_n(-0.034, 0.034, nv - 1)?;
            p.data_mut().qpos_mut()[1..].copy_from_slice(&rest);
        }
        let qvel = rng.randn_n(nv);
        for (v, r) in p.data_mut().qvel_mut().iter_mut().zip(qvel) {
            *v = 0.01 * r;
        }
        Ok(())
    }

    fn observe(&self, p: &Physics, out: &mut ObsWriter) {
        let r = p.body_xmat(self.pole);
        out.put(self.cart_position(p));
        out.put(r[8]); // zz
        out.put(r[2]); // xz
        out.put_all(p.data().qvel());
    }

    fn reward(&self, p: &Physics) -> f64 {
        let x = self.cart_position(p);
        let c = self.pole_angle_cosine(p);
        if self.sparse {
            let cart_in_bounds = tolerance(x, (-0.25, 0.25), 0.0, Sigmoid::Gaussian, 0.1);
            let angle_in_bounds = tolerance(c, (0.995, 1.0), 0.0, Sigmoid::Gaussian, 0.1);
            return cart_in_bounds * angle_in_bounds;
        }
        let upright = (c + 1.0) / 2.0;
        let centered = (1.0 + tolerance_default(x, (0.0, 0.0), 2.0)) / 2.0;
        let ctrl = p.data().ctrl()[0];
        let small_control = (4.0 + tolerance(ctrl, (0.0, 0.0), 1.0, Sigmoid::Quadratic, 0.0)) / 5.0;
        let angular_vel = &p.data().qvel()[1..];
        let small_velocity = angular_vel
            .iter()
            .map(|&w| tolerance_default(w, (0.0, 0.0), 5.0))
            .fold(f64::INFINITY, f64::min);
        let small_velocity = (1.0 + small_velocity) / 2.0;
        upright * small_control * small_velocity * centered
    }
}
