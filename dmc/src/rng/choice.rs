//! `choice(a, p=...)` with replacement, as the legacy `RandomState` does it: validate `p`
//! (Kahan sum within `sqrt(eps)` of 1, no NaN, no negatives), then `cdf = cumsum(p)`,
//! `cdf /= cdf[-1]`, one `random_sample()`, and `cdf.searchsorted(u, side='right')`.

use super::{RandomState, RngError};

impl RandomState {
    /// `choice(len(p), p=p)`: the index drawn with probabilities `p`.
    pub fn choice_index(&mut self, p: &[f64]) -> Result<usize, RngError> {
        let cdf = normalised_cdf(p)?;
        let u = self.random_sample();
        // side='right': the number of cdf entries <= u. A rounding-short cdf[-1] cannot
        // happen (it is divided by itself), but clamp so an index is always valid.
        Ok(cdf.partition_point(|&c| c <= u).min(p.len() - 1))
    }

    /// `choice(items, p=p)`: the item drawn with probabilities `p` (one per item).
    pub fn choice<'a, T>(&mut self, items: &'a [T], p: &[f64]) -> Result<&'a T, RngError> {
        if items.len() != p.len() {
            return Err(RngError::BadProbabilities(format!(
                "'a' and 'p' must have same size ({} items, {} probabilities)",
                items.len(),
                p.len()
            )));
        }
        let index = self.choice_index(p)?;
        Ok(&items[index])
    }

    /// `choice(n)` without probabilities: `randint(0, n)`.
    pub fn choice_uniform(&mut self, n: usize) -> Result<usize, RngError> {
        let n = i64::try_from(n).map_err(|_| RngError::EmptyPopulation)?;
        if n == 0 {
            return Err(RngError::EmptyPopulation);
        }
        // 0 <= value < n, so it fits back into usize.
        Ok(self.randint(0, n)? as usize)
    }
}

fn normalised_cdf(p: &[f64]) -> Result<Vec<f64>, RngError> {
    if p.is_empty() {
        return Err(RngError::EmptyPopulation);
    }
    let sum = kahan_sum(p);
    if sum.is_nan() {
        return Err(RngError::BadProbabilities(
            "probabilities contain NaN".into(),
        ));
    }
    if p.iter().any(|&x| x < 0.0) {
        return Err(RngError::BadProbabilities(
            "probabilities are not non-negative".into(),
        ));
    }
    // numpy's tolerance for float64 p: sqrt(finfo(float64).eps).
    let atol = f64::EPSILON.sqrt();
    if (sum - 1.0).abs() > atol {
        return Err(RngError::BadProbabilities(format!(
            "probabilities do not sum to 1 (sum {sum})"
        )));
    }
    let mut cdf: Vec<f64> = p
        .iter()
        .scan(0.0, |acc, &x| {
            *acc += x;
            Some(*acc)
        })
        .collect();
    let last = cdf[cdf.len() - 1];
    for c in &mut cdf {
        *c /= last;
    }
    Ok(cdf)
}

/// numpy's `kahan_sum` (compensated summation), used only to validate `p`.
fn kahan_sum(values: &[f64]) -> f64 {
    let mut sum = values[0];
    let mut c = 0.0;
    for &x in &values[1..] {
        let y = x - c;
        let t = sum + y;
        c = (t - sum) - y;
        sum = t;
    }
    sum
}
