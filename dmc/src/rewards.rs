//! dm_control's reward shaping (`dm_control/utils/rewards.py`): [`tolerance`] and its
//! sigmoids, exactly as TASKS.md §0.1 specifies.

/// The shape of the fall-off outside the bounds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sigmoid {
    /// exp(−½(d·s)²).
    Gaussian,
    /// 1/cosh(d·s).
    Hyperbolic,
    /// 1/((d·s)² + 1).
    LongTail,
    /// 1/(|d|·s + 1).
    Reciprocal,
    /// (1 + cos(π·d·s))/2 inside |d·s| < 1.
    Cosine,
    /// 1 − d·s inside |d·s| < 1.
    Linear,
    /// 1 − (d·s)² inside |d·s| < 1.
    Quadratic,
    /// 1 − tanh(d·s)².
    TanhSquared,
}

/// σ(d) with σ(0) = 1 and σ(1) = `value_at_1`.
fn sigmoid(d: f64, value_at_1: f64, kind: Sigmoid) -> f64 {
    let v = value_at_1;
    match kind {
        Sigmoid::Gaussian => {
            let s = (-2.0 * v.ln()).sqrt();
            (-0.5 * (d * s) * (d * s)).exp()
        }
        Sigmoid::Hyperbolic => {
            let s = (1.0 / v).acosh();
            1.0 / (d * s).cosh()
        }
        Sigmoid::LongTail => {
            let s = (1.0 / v - 1.0).sqrt();
            1.0 / ((d * s) * (d * s) + 1.0)
        }
        Sigmoid::Reciprocal => {
            let s = 1.0 / v - 1.0;
            1.0 / (d.abs() * s + 1.0)
        }
        Sigmoid::Cosine => {
            let s = (2.0 * v - 1.0).acos() / std::f64::consts::PI;
            let sd = d * s;
            if sd.abs() < 1.0 {
                (1.0 + (std::f64::consts::PI * sd).cos()) / 2.0
            } else {
                0.0
            }
        }
        Sigmoid::Linear => {
            let s = 1.0 - v;
            let sd = d * s;
            if sd.abs() < 1.0 {
                1.0 - sd
            } else {
                0.0
            }
        }
        Sigmoid::Quadratic => {
            let s = (1.0 - v).sqrt();
            let sd = d * s;
            if sd.abs() < 1.0 {
                1.0 - sd * sd
            } else {
                0.0
            }
        }
        Sigmoid::TanhSquared => {
            let s = (1.0 - v).sqrt().atanh();
            1.0 - (d * s).tanh().powi(2)
        }
    }
}

/// `tolerance(x, bounds=(lo, hi), margin, sigmoid, value_at_margin)`: 1 inside the
/// bounds (inclusive), falling off outside them over `margin`. With `margin == 0` it is
/// an indicator. The arguments are constants of the task code, checked in debug builds.
pub fn tolerance(
    x: f64,
    bounds: (f64, f64),
    margin: f64,
    kind: Sigmoid,
    value_at_margin: f64,
) -> f64 {
    let (lo, hi) = bounds;
    debug_assert!(lo <= hi && margin >= 0.0, "tolerance: bad bounds or margin");
    let in_bounds = lo <= x && x <= hi;
    if margin == 0.0 {
        return if in_bounds { 1.0 } else { 0.0 };
    }
    if in_bounds {
        return 1.0;
    }
    let d = if x < lo {
        (lo - x) / margin
    } else {
        (x - hi) / margin
    };
    sigmoid(d, value_at_margin, kind)
}

/// `tolerance` with dm_control's defaults: gaussian, value 0.1 at the margin.
pub fn tolerance_default(x: f64, bounds: (f64, f64), margin: f64) -> f64 {
    tolerance(x, bounds, margin, Sigmoid::Gaussian, 0.1)
}

/// numpy's `mean` of a 1-D float64 array: its pairwise sum (8 accumulators for 8 to 128
/// values, halves above that), divided by the length. Task rewards average tolerances
/// with `.mean()`; summing in numpy's order keeps them bit-identical.
pub fn numpy_mean(x: &[f64]) -> f64 {
    numpy_pairwise_sum(x) / x.len() as f64
}

/// numpy's `pairwise_sum` for a contiguous float64 array (`add.reduce`).
fn numpy_pairwise_sum(a: &[f64]) -> f64 {
    let n = a.len();
    if n < 8 {
        return a.iter().fold(0.0, |s, &v| s + v);
    }
    if n <= 128 {
        let mut r = [0.0; 8];
        r.copy_from_slice(&a[..8]);
        let full = n - n % 8;
        for block in a[8..full].chunks_exact(8) {
            for (acc, &v) in r.iter_mut().zip(block) {
                *acc += v;
            }
        }
        let res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        return a[full..].iter().fold(res, |s, &v| s + v);
    }
    let half = n / 2;
    let half = half - half % 8;
    numpy_pairwise_sum(&a[..half]) + numpy_pairwise_sum(&a[half..])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn indicator_without_margin() {
        assert_eq!(tolerance(0.5, (0.0, 1.0), 0.0, Sigmoid::Gaussian, 0.1), 1.0);
        assert_eq!(tolerance(1.0, (0.0, 1.0), 0.0, Sigmoid::Gaussian, 0.1), 1.0);
        assert_eq!(
            tolerance(1.0001, (0.0, 1.0), 0.0, Sigmoid::Gaussian, 0.1),
            0.0
        );
    }

    #[test]
    fn value_at_margin_is_reached_at_one_margin() {
        for kind in [
            Sigmoid::Gaussian,
            Sigmoid::Hyperbolic,
            Sigmoid::LongTail,
            Sigmoid::Reciprocal,
            Sigmoid::Cosine,
            Sigmoid::Linear,
            Sigmoid::Quadratic,
            Sigmoid::TanhSquared,
        ] {
            let v = tolerance(3.0, (0.0, 1.0), 2.0, kind, 0.3);
            assert!((v - 0.3).abs() < 1e-12, "{kind:?}: {v}");
        }
    }

    #[test]
    fn closed_forms_of_tasks_md() {
        // tol(u, margin=1, quadratic, 0) = 1 - u^2 inside |u| < 1.
        assert!((tolerance(0.5, (0.0, 0.0), 1.0, Sigmoid::Quadratic, 0.0) - 0.75).abs() < 1e-15);
        assert_eq!(
            tolerance(1.5, (0.0, 0.0), 1.0, Sigmoid::Quadratic, 0.0),
            0.0
        );
        // tol(x, (a, inf), margin=a, linear, 0) = clip(x/a, 0, 1).
        assert!(
            (tolerance(0.3, (1.0, f64::INFINITY), 1.0, Sigmoid::Linear, 0.0) - 0.3).abs() < 1e-15
        );
        // gaussian equals v^(d^2).
        let g = tolerance(2.5, (0.0, 1.0), 1.0, Sigmoid::Gaussian, 0.1);
        assert!((g - 0.1f64.powf(1.5 * 1.5)).abs() < 1e-15);
    }

    #[test]
    fn numpy_mean_matches_numpy() {
        // 21 values (humanoid's actuator count) whose numpy 2.4.6 mean, 306.0158230806351,
        // differs from the left-to-right sum's 306.015823080635.
        let x = [
            0.0,
            3.61615431964962,
            67.4287911628145,
            895.6986856800477,
            9958.8084453764,
            0.9612752029752999,
            7.965654722360868,
            52.40443416872761,
            180.5962678942329,
            -1872.9466354290316,
            -0.5298361409084934,
            -8.006667821758176,
            -96.31309305733164,
            -995.2398257691627,
            -8926.476794282346,
            -0.669239857276262,
            -3.5525355998804264,
            0.6814640074770175,
            367.96051057238463,
            6793.046521448148,
            0.8987080958116269,
        ];
        let sequential = x.iter().sum::<f64>() / 21.0;
        assert_eq!(numpy_mean(&x), 306.0158230806351);
        assert_ne!(sequential, 306.0158230806351);
        assert_eq!(numpy_mean(&[1.0, 2.0, 4.0]), 7.0 / 3.0);
    }
}
