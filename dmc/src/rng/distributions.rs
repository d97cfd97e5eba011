//! Continuous draws: `random_sample`/`rand`, the legacy Gaussian (`standard_normal`, `randn`,
//! `normal`) and `uniform`, each with numpy's exact arithmetic.

use super::{RandomState, RngError};

impl RandomState {
    /// `random_sample()`: a double in [0, 1) from two words, `(a >> 5, b >> 6)`.
    pub fn random_sample(&mut self) -> f64 {
        self.mt.next_f64()
    }

    /// `random_sample(n)`: `n` doubles in [0, 1), in stream order.
    pub fn random_sample_n(&mut self, n: usize) -> Vec<f64> {
        (0..n).map(|_| self.random_sample()).collect()
    }

    /// `rand()`: the same draw as [`RandomState::random_sample`].
    pub fn rand(&mut self) -> f64 {
        self.random_sample()
    }

    /// `rand(n)`: the same draws as [`RandomState::random_sample_n`].
    pub fn rand_n(&mut self, n: usize) -> Vec<f64> {
        self.random_sample_n(n)
    }

    /// `standard_normal()` (`legacy_gauss`): the polar Box–Muller method. Each accepted pair
    /// `(x1, x2)` yields `f·x2` now and caches `f·x1` for the next call, so Gaussians consume
    /// words only every other call; a cached value survives other kinds of draws in between.
    pub fn standard_normal(&mut self) -> f64 {
        if let Some(cached) = self.gauss.take() {
            return cached;
        }
        loop {
            let x1 = 2.0 * self.random_sample() - 1.0;
            let x2 = 2.0 * self.random_sample() - 1.0;
            let r2 = x1 * x1 + x2 * x2;
            if r2 < 1.0 && r2 != 0.0 {
                let f = (-2.0 * r2.ln() / r2).sqrt();
                self.gauss = Some(f * x1);
                return f * x2;
            }
        }
    }

    /// `standard_normal(n)`: `n` Gaussians in stream order.
    pub fn standard_normal_n(&mut self, n: usize) -> Vec<f64> {
        (0..n).map(|_| self.standard_normal()).collect()
    }

    /// `randn()`: the same draw as [`RandomState::standard_normal`].
    pub fn randn(&mut self) -> f64 {
        self.standard_normal()
    }

    /// `randn(n)`: the same draws as [`RandomState::standard_normal_n`].
    pub fn randn_n(&mut self, n: usize) -> Vec<f64> {
        self.standard_normal_n(n)
    }

    /// `normal(loc, scale)` (`legacy_normal`): `loc + scale·gauss`. Like numpy, a negative
    /// scale (including `-0.0`) is rejected before anything is drawn.
    pub fn normal(&mut self, loc: f64, scale: f64) -> Result<f64, RngError> {
        check_scale(scale)?;
        Ok(loc + scale * self.standard_normal())
    }

    /// `normal(loc, scale, n)`: `n` draws of [`RandomState::normal`].
    pub fn normal_n(&mut self, loc: f64, scale: f64, n: usize) -> Result<Vec<f64>, RngError> {
        check_scale(scale)?;
        Ok((0..n)
            .map(|_| loc + scale * self.standard_normal())
            .collect())
    }

    /// `uniform(low, high)`: `low + (high - low)·random_sample()`. A non-finite `high - low`
    /// is an error (numpy's `OverflowError`), raised before anything is drawn.
    pub fn uniform(&mut self, low: f64, high: f64) -> Result<f64, RngError> {
        let range = finite_range(low, high)?;
        Ok(low + range * self.random_sample())
    }

    /// `uniform(low, high, n)` for scalar bounds.
    pub fn uniform_n(&mut self, low: f64, high: f64, n: usize) -> Result<Vec<f64>, RngError> {
        let range = finite_range(low, high)?;
        Ok((0..n).map(|_| low + range * self.random_sample()).collect())
    }

    /// `uniform(low, high)` for array bounds of equal length (as dm_control calls it with an
    /// action spec's minimum and maximum): element `i` is `low[i] + (high[i] - low[i])·u_i`.
    /// All ranges are checked before the first draw, as numpy does.
    pub fn uniform_each(&mut self, low: &[f64], high: &[f64]) -> Result<Vec<f64>, RngError> {
        if low.len() != high.len() {
            return Err(RngError::LengthMismatch {
                what: "uniform(low, high)",
                left: low.len(),
                right: high.len(),
            });
        }
        let ranges = low
            .iter()
            .zip(high)
            .map(|(&lo, &hi)| finite_range(lo, hi))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(low
            .iter()
            .zip(ranges)
            .map(|(&lo, range)| lo + range * self.random_sample())
            .collect())
    }
}

/// numpy's `CONS_NON_NEGATIVE`: NaN passes, anything with the sign bit set fails.
fn check_scale(scale: f64) -> Result<(), RngError> {
    if !scale.is_nan() && scale.is_sign_negative() {
        return Err(RngError::NegativeScale(scale));
    }
    Ok(())
}

fn finite_range(low: f64, high: f64) -> Result<f64, RngError> {
    let range = high - low;
    if range.is_finite() {
        Ok(range)
    } else {
        Err(RngError::NonFiniteRange { low, high })
    }
}
