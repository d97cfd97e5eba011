//! The categorical value distribution (D3RQ.md, "Support and projection"): the fixed support,
//! the C51 projection of a Bellman-shifted distribution onto it, the per-sample choice of the
//! target head with the lower expected value, and the losses.

use tch::{Device, Kind, Tensor};

/// `N` atoms evenly spaced on `[v_min, v_max]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Support {
    /// Lowest atom.
    pub v_min: f64,
    /// Highest atom.
    pub v_max: f64,
    /// Number of atoms.
    pub atoms: i64,
}

impl Support {
    /// Spacing Δ between atoms.
    pub fn delta(&self) -> f64 {
        (self.v_max - self.v_min) / (self.atoms - 1) as f64
    }

    /// The atoms z_i = v_min + iΔ as `f32[N]`.
    pub fn values(&self, device: Device) -> Tensor {
        Tensor::linspace(self.v_min, self.v_max, self.atoms, (Kind::Float, device))
    }

    /// Projects the distribution `probs: [B, N]` shifted by `reward + discount · z` (`reward`,
    /// `discount`: `[B]` or `[B, 1]`) back onto the support: Tz_i = clip(R + γ_n z_i),
    /// b = (Tz_i − v_min)/Δ, mass p_i to ⌊b⌋ and ⌈b⌉ in proportion (1 − (b − ⌊b⌋), b − ⌊b⌋).
    /// When b is an integer both indices coincide and the whole mass stays there; each row of
    /// the result sums to the row sum of `probs`.
    pub fn project(
        &self,
        probs: &Tensor,
        reward: &Tensor,
        discount: &Tensor,
        atoms: &Tensor,
    ) -> Tensor {
        let reward = reward.reshape([-1, 1]);
        let discount = discount.reshape([-1, 1]);
        let tz = (reward + discount * atoms.unsqueeze(0)).clamp(self.v_min, self.v_max);
        // Clamping b as well keeps float rounding at v_max from indexing past the last atom.
        let b = ((tz - self.v_min) / self.delta()).clamp(0.0, (self.atoms - 1) as f64);
        let lower = b.floor();
        let upper = b.ceil();
        let upper_weight = &b - &lower;
        let lower_weight = 1.0 - &upper_weight;
        let mut out = probs.zeros_like();
        let _ = out.scatter_add_(1, &lower.to_kind(Kind::Int64), &(probs * lower_weight));
        let _ = out.scatter_add_(1, &upper.to_kind(Kind::Int64), &(probs * upper_weight));
        out
    }
}

/// Expected values Σ_i p_i z_i of distributions `[..., N]` → `[...]`.
pub fn expectation(probs: &Tensor, atoms: &Tensor) -> Tensor {
    (probs * atoms).sum_dim_intlist(-1, false, Kind::Float)
}

/// For each sample, the distribution of the head with the lower expected value (D3RQ.md
/// critic update step 4): `probs: [2, B, N]` → `[B, N]`. Ties take head 0.
pub fn lower_mean_head(probs: &Tensor, atoms: &Tensor) -> Tensor {
    let means = expectation(probs, atoms); // [2, B]
    let first_is_lower = means.get(0).le_tensor(&means.get(1)).unsqueeze(-1); // [B, 1]
    probs.get(0).where_self(&first_is_lower, &probs.get(1))
}

/// Σ_k cross-entropy(target, softmax(logits_k)), mean over the batch: `logits: [K, B, N]`,
/// `target: [B, N]`.
pub fn critic_loss(logits: &Tensor, target: &Tensor) -> Tensor {
    let log_p = logits.log_softmax(-1, Kind::Float);
    let per_head = -(target.unsqueeze(0) * log_p).sum_dim_intlist(-1, false, Kind::Float); // [K, B]
    per_head
        .sum_dim_intlist(0, false, Kind::Float)
        .mean(Kind::Float)
}

/// The actor's loss from per-head values `q: [K, B]`: −mean_b min_k q_k, the minimum taken per
/// sample (not over batch means).
pub fn actor_loss(q: &Tensor) -> Tensor {
    -q.amin(0, false).mean(Kind::Float)
}

#[cfg(test)]
mod tests;
