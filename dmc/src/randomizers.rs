//! dm_control's `suite/utils/randomizers.py`.

use mujoco::sys::mjtJoint_;

use crate::error::Result;
use crate::physics::Physics;
use crate::rng::RandomState;

/// numpy's `np.linalg.norm` of a short vector: `sqrt(dot(x, x))`.
pub fn norm(x: &[f64]) -> f64 {
    x.iter().map(|v| v * v).sum::<f64>().sqrt()
}

/// `randomize_limited_and_rotational_joints`: in joint order, a limited hinge or slide
/// gets U(range); a limited ball a random rotation of angle U(0, range_hi); an unlimited
/// hinge U(−π, π); an unlimited ball randn(4)/norm; a free joint only its quaternion,
/// rand(4)/norm (positive orthant, a dm_control quirk kept for compatibility). Unlimited
/// slides and free-joint positions are left as they are.
pub fn randomize_limited_and_rotational_joints(
    physics: &mut Physics,
    rng: &mut RandomState,
) -> Result<()> {
    let njnt = physics.model().njnt();
    for j in 0..njnt {
        let m = physics.model();
        let kind = m.jnt_type()[j];
        let limited = m.jnt_limited()[j] != 0;
        let (lo, hi) = (m.jnt_range()[2 * j], m.jnt_range()[2 * j + 1]);
        let adr = m.jnt_qposadr()[j] as usize;
        let hinge = mjtJoint_::mjJNT_HINGE as i32;
        let slide = mjtJoint_::mjJNT_SLIDE as i32;
        let ball = mjtJoint_::mjJNT_BALL as i32;
        let free = mjtJoint_::mjJNT_FREE as i32;
        let qpos = physics.data_mut().qpos_mut();
        if limited {
            if kind == hinge || kind == slide {
                qpos[adr] = rng.uniform(lo, hi)?;
            } else if kind == ball {
                let q = random_limited_quaternion(rng, hi)?;
                qpos[adr..adr + 4].copy_from_slice(&q);
            }
        } else if kind == hinge {
            qpos[adr] = rng.uniform(-std::f64::consts::PI, std::f64::consts::PI)?;
        } else if kind == ball {
            let mut q = [0.0; 4];
            for v in q.iter_mut() {
                *v = rng.randn();
            }
            let n = norm(&q);
            for (dst, v) in qpos[adr..adr + 4].iter_mut().zip(q) {
                *dst = v / n;
            }
        } else if kind == free {
            let mut q = [0.0; 4];
            for v in q.iter_mut() {
                *v = rng.rand();
            }
            let n = norm(&q);
            for (dst, v) in qpos[adr + 3..adr + 7].iter_mut().zip(q) {
                *dst = v / n;
            }
        }
    }
    Ok(())
}

/// `random_limited_quaternion`: axis randn(3)/norm, angle U(0, limit), as
/// `mju_axisAngle2Quat` builds it.
fn random_limited_quaternion(rng: &mut RandomState, limit: f64) -> Result<[f64; 4]> {
    let mut axis = [rng.randn(), rng.randn(), rng.randn()];
    let n = norm(&axis);
    for v in axis.iter_mut() {
        *v /= n;
    }
    let angle = rng.uniform(0.0, limit)?;
    let mut quat = [0.0; 4];
    // SAFETY: quat holds 4 numbers and axis 3, as mju_axisAngle2Quat reads and writes.
    unsafe { mujoco::sys::mju_axisAngle2Quat(quat.as_mut_ptr(), axis.as_ptr(), angle) };
    Ok(quat)
}
