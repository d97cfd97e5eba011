//! dm_control's `suite/utils/randomizers.py`.

use mujoco::sys::mjtJoint_;

use crate::error::Result;
use crate::physics::Physics;
use crate::rng::RandomState;

/// numpy's `np.linalg.norm` of a short vector: `sqrt(dot(x, x))`, bit for bit. The dot is
/// OpenBLAS' `ddot`, whose x86-64 kernels sum fewer than 16 values one after the other with
/// fused multiply-adds (`d = fma(x_i, x_i, d)`); a plain `Σ x_i²` is 1 ulp off for about one
/// vector in ten (checked against numpy 2.4.6, the traces' version, for 2 to 15 values).
pub fn norm(x: &[f64]) -> f64 {
    x.iter().fold(0.0, |d, &v| v.mul_add(v, d)).sqrt()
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

#[cfg(test)]
mod tests {
    use super::norm;

    /// `np.linalg.norm` values from numpy 2.4.6 for vectors where a plain sum of squares
    /// rounds differently (the first is `RandomState(100).randn(4)`, quadruped's seed 100).
    #[test]
    fn norm_matches_numpy_bit_for_bit() {
        let cases: [([f64; 4], f64); 3] = [
            (
                [
                    0.9813207869512316,
                    0.5142188413943821,
                    0.22117966922140045,
                    -1.0700433305682933,
                ],
                1.5560606283555083,
            ),
            (
                [
                    -0.32623805920230253,
                    0.055676014854776905,
                    0.22239960855530486,
                    -1.4432169952253369,
                ],
                1.4972868700068793,
            ),
            (
                [
                    -0.7563523055944354,
                    0.8164540110192858,
                    0.7504447615341785,
                    -0.4559469274680022,
                ],
                1.4176462545603892,
            ),
        ];
        for (x, expected) in cases {
            assert_eq!(norm(&x), expected, "norm({x:?})");
        }
    }
}
