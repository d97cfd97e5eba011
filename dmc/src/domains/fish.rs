//! fish: upright, swim (dm_control/suite/fish.py).
//!
//! A fish in a viscous medium (no gravity, no contacts). Upright rewards a vertical torso;
//! swim rewards bringing the mouth to a randomly placed target sphere.

use mujoco::Model;

use crate::error::Result;
use crate::observation::ObsWriter;
use crate::physics::Physics;
use crate::randomizers::norm;
use crate::rewards::tolerance_default;
use crate::rng::RandomState;
use crate::task::{Domain, ModelSource, Task, TaskDef};

const MODEL: ModelSource = ModelSource {
    file: "fish.xml",
    build: None,
};

/// The actuated fin and tail joints, in observation order.
const JOINTS: [&str; 7] = [
    "tail1",
    "tail_twist",
    "tail2",
    "finright_roll",
    "finright_pitch",
    "finleft_roll",
    "finleft_pitch",
];

/// What the fish tasks share (swim also observes the target).
const DOMAIN: Domain = Domain {
    name: "fish",
    model: MODEL,
    control_timestep: Some(0.04),
    time_limit: 40.0,
    observations: &[
        ("joint_angles", &[7]),
        ("upright", &[]),
        ("velocity", &[13]),
    ],
    pixel_camera: 0,
};

/// The fish tasks.
pub const TASKS: &[TaskDef] = &[
    DOMAIN.task("upright", |m| Fish::boxed(m, false)),
    DOMAIN
        .task("swim", |m| Fish::boxed(m, true))
        .with_observations(&[
            ("joint_angles", &[7]),
            ("upright", &[]),
            ("target", &[3]),
            ("velocity", &[13]),
        ]),
];

struct Fish {
    swim: bool,
    root: usize,
    joints: [usize; 7],
    torso: usize,
    mouth: usize,
    target: usize,
}

impl Fish {
    fn boxed(m: &Model, swim: bool) -> Result<Box<dyn Task>> {
        let mut joints = [0; 7];
        for (id, name) in joints.iter_mut().zip(JOINTS) {
            *id = m.joint_id(name)?;
        }
        Ok(Box::new(Fish {
            swim,
            root: m.joint_id("root")?,
            joints,
            torso: m.body_id("torso")?,
            mouth: m.geom_id("mouth")?,
            target: m.geom_id("target")?,
        }))
    }

    /// R_torso.zz: the world-z component of the torso's z axis.
    fn upright(&self, p: &Physics) -> f64 {
        p.body_xmat(self.torso)[8]
    }

    /// The target seen from the mouth, in the mouth geom's frame: Gᵀ·(target − mouth).
    fn mouth_to_target(&self, p: &Physics) -> [f64; 3] {
        let (t, m) = (p.geom_xpos(self.target), p.geom_xpos(self.mouth));
        let d = [t[0] - m[0], t[1] - m[1], t[2] - m[2]];
        let g = &p.data().geom_xmat()[9 * self.mouth..9 * self.mouth + 9];
        // numpy's d.dot(G): element j is sum_i d[i]·G[i][j], summed in i order.
        let mut out = [0.0; 3];
        for (j, o) in out.iter_mut().enumerate() {
            *o = d[0] * g[j] + d[1] * g[3 + j] + d[2] * g[6 + j];
        }
        out
    }
}

impl Task for Fish {
    fn initialize_episode(&mut self, p: &mut Physics, rng: &mut RandomState) -> Result<()> {
        let quat = rng.randn_n(4);
        let n = norm(&quat);
        let adr = p.model().jnt_qposadr()[self.root] as usize;
        for (q, v) in p.data_mut().qpos_mut()[adr + 3..adr + 7]
            .iter_mut()
            .zip(&quat)
        {
            *q = v / n;
        }
        for &j in &self.joints {
            let v = rng.uniform(-0.2, 0.2)?;
            p.set_joint_qpos(j, v);
        }
        let target = self.target;
        if self.swim {
            let x = rng.uniform(-0.4, 0.4)?;
            let y = rng.uniform(-0.4, 0.4)?;
            let z = rng.uniform(0.1, 0.3)?;
            p.model_mut()?.geom_pos_mut()[3 * target..3 * target + 3].copy_from_slice(&[x, y, z]);
        } else {
            // The target is irrelevant to this task: hide it (visual only).
            p.model_mut()?.geom_rgba_mut()[4 * target + 3] = 0.0;
        }
        Ok(())
    }

    fn observe(&self, p: &Physics, out: &mut ObsWriter) {
        for &j in &self.joints {
            out.put(p.joint_qpos(j));
        }
        out.put(self.upright(p));
        if self.swim {
            out.put_all(&self.mouth_to_target(p));
        }
        out.put_all(p.data().qvel());
    }

    fn reward(&self, p: &Physics) -> f64 {
        let upright = self.upright(p);
        if !self.swim {
            return tolerance_default(upright, (1.0, 1.0), 1.0);
        }
        let size = p.model().geom_size();
        let radii = size[3 * self.mouth] + size[3 * self.target];
        let in_target =
            tolerance_default(norm(&self.mouth_to_target(p)), (0.0, radii), 2.0 * radii);
        let is_upright = 0.5 * (upright + 1.0);
        (7.0 * in_target + is_upright) / 8.0
    }
}
