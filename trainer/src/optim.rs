//! Adam as PyTorch defines it (β = (0.9, 0.999), ε = 1e-8, no weight decay), over explicit
//! gradients, with its state as named tensors so checkpoints can hold it (tch's optimiser
//! wrapper keeps its state inside libtorch, out of reach).

use tch::{Kind, Tensor};

/// Adam over a fixed, ordered list of parameters.
#[derive(Debug)]
pub struct Adam {
    /// Learning rate.
    pub lr: f64,
    beta1: f64,
    beta2: f64,
    eps: f64,
    steps: i64,
    params: Vec<(String, Tensor)>,
    exp_avg: Vec<Tensor>,
    exp_avg_sq: Vec<Tensor>,
}

/// Why an optimiser state could not be restored.
#[derive(Debug, thiserror::Error)]
pub enum AdamStateError {
    /// A tensor the state needs is absent.
    #[error("optimiser state lacks `{0}`")]
    Missing(String),
    /// A tensor has another shape than its parameter.
    #[error("optimiser state `{name}` has shape {got:?}, its parameter {expected:?}")]
    Shape {
        /// Tensor name.
        name: String,
        /// Stored shape.
        got: Vec<i64>,
        /// Parameter shape.
        expected: Vec<i64>,
    },
    /// libtorch refused a copy.
    #[error("optimiser state `{0}`: {1}")]
    Torch(String, tch::TchError),
}

impl Adam {
    /// Adam at learning rate `lr` over `params` (name, tensor), in that order.
    pub fn new(lr: f64, params: Vec<(String, Tensor)>) -> Self {
        let exp_avg = params.iter().map(|(_, p)| p.zeros_like()).collect();
        let exp_avg_sq = params.iter().map(|(_, p)| p.zeros_like()).collect();
        Self {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            steps: 0,
            params,
            exp_avg,
            exp_avg_sq,
        }
    }

    /// The parameters, in order.
    pub fn params(&self) -> Vec<&Tensor> {
        self.params.iter().map(|(_, p)| p).collect()
    }

    /// The parameters' names, in order.
    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.params.iter().map(|(n, _)| n.as_str())
    }

    /// Steps taken (the tests read it; checkpoints hold it with the moments).
    #[cfg(test)]
    pub fn steps(&self) -> i64 {
        self.steps
    }

    /// One Adam step with `grads[i]` for parameter `i` (an undefined gradient skips it).
    pub fn step(&mut self, grads: &[Tensor]) {
        debug_assert_eq!(grads.len(), self.params.len());
        self.steps += 1;
        let bc1 = 1.0 - self.beta1.powi(self.steps as i32);
        let bc2 = 1.0 - self.beta2.powi(self.steps as i32);
        let step_size = self.lr / bc1;
        let bc2_sqrt = bc2.sqrt();
        tch::no_grad(|| {
            for (i, g) in grads.iter().enumerate() {
                if !g.defined() {
                    continue;
                }
                let p = &mut self.params[i].1;
                let m = &mut self.exp_avg[i];
                let v = &mut self.exp_avg_sq[i];
                // m ← β1 m + (1 − β1) g;  v ← β2 v + (1 − β2) g².
                let _ = m.lerp_(g, 1.0 - self.beta1);
                let _ = v.lerp_(&(g * g), 1.0 - self.beta2);
                // p ← p − lr/bc1 · m / (√v / √bc2 + ε), PyTorch's operation order.
                let denom = v.sqrt() / bc2_sqrt + self.eps;
                let _ = p.addcdiv_(&(m.shallow_clone() * -step_size), &denom);
            }
        });
    }

    /// The state as named tensors: `prefix.exp_avg.<param>`, `prefix.exp_avg_sq.<param>` and
    /// `prefix.steps`.
    pub fn state(&self, prefix: &str) -> Vec<(String, Tensor)> {
        let mut out = Vec::with_capacity(2 * self.params.len() + 1);
        for (i, (name, _)) in self.params.iter().enumerate() {
            out.push((
                format!("{prefix}.exp_avg.{name}"),
                self.exp_avg[i].shallow_clone(),
            ));
            out.push((
                format!("{prefix}.exp_avg_sq.{name}"),
                self.exp_avg_sq[i].shallow_clone(),
            ));
        }
        out.push((
            format!("{prefix}.steps"),
            Tensor::from_slice(&[self.steps]).to_kind(Kind::Int64),
        ));
        out
    }

    /// Restores a state written by [`Adam::state`]; `find` looks tensors up by name.
    pub fn load_state<'a>(
        &mut self,
        prefix: &str,
        find: impl Fn(&str) -> Option<&'a Tensor>,
    ) -> Result<(), AdamStateError> {
        let steps_name = format!("{prefix}.steps");
        let steps = find(&steps_name).ok_or_else(|| AdamStateError::Missing(steps_name.clone()))?;
        let steps = steps
            .f_int64_value(&[0])
            .map_err(|e| AdamStateError::Torch(steps_name.clone(), e))?;
        for (i, (name, p)) in self.params.iter().enumerate() {
            for (kind, dst) in [
                ("exp_avg", &mut self.exp_avg[i]),
                ("exp_avg_sq", &mut self.exp_avg_sq[i]),
            ] {
                let key = format!("{prefix}.{kind}.{name}");
                let src = find(&key).ok_or_else(|| AdamStateError::Missing(key.clone()))?;
                if src.size() != p.size() {
                    return Err(AdamStateError::Shape {
                        name: key,
                        got: src.size(),
                        expected: p.size(),
                    });
                }
                tch::no_grad(|| dst.f_copy_(src)).map_err(|e| AdamStateError::Torch(key, e))?;
            }
        }
        self.steps = steps;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_steps_match_hand_computed_adam() {
        crate::test_threads();
        let p = Tensor::from_slice(&[1.0f32, -2.0]).set_requires_grad(true);
        let mut opt = Adam::new(0.1, vec![("p".into(), p.shallow_clone())]);
        let g1 = Tensor::from_slice(&[0.5f32, -1.0]);
        let g2 = Tensor::from_slice(&[0.1f32, 2.0]);
        opt.step(&[g1]);
        // Step 1: m̂ = g, v̂ = g², update = lr · g/(|g| + ε) = ±0.1.
        let after1: Vec<f32> = Vec::try_from(&p.detach()).unwrap();
        assert!(
            (after1[0] - 0.9).abs() < 1e-6 && (after1[1] + 1.9).abs() < 1e-6,
            "{after1:?}"
        );
        opt.step(&[g2]);
        // Step 2 by the formula in f64.
        let expect = |p1: f64, g1: f64, g2: f64| {
            let m = 0.9 * (0.1 * g1) + 0.1 * g2;
            let v = 0.999 * (0.001 * g1 * g1) + 0.001 * g2 * g2;
            let (bc1, bc2) = (1.0 - 0.81, 1.0 - 0.999f64.powi(2));
            p1 - 0.1 / bc1 * m / ((v.sqrt() / bc2.sqrt()) + 1e-8)
        };
        let after2: Vec<f32> = Vec::try_from(&p.detach()).unwrap();
        assert!(
            (after2[0] as f64 - expect(0.9, 0.5, 0.1)).abs() < 1e-5,
            "{after2:?}"
        );
        assert!(
            (after2[1] as f64 - expect(-1.9, -1.0, 2.0)).abs() < 1e-5,
            "{after2:?}"
        );
    }

    #[test]
    fn state_round_trips_and_mismatches_are_named() {
        crate::test_threads();
        let p = Tensor::from_slice(&[1.0f32, 2.0]).set_requires_grad(true);
        let mut a = Adam::new(0.01, vec![("w".into(), p.shallow_clone())]);
        a.step(&[Tensor::from_slice(&[1.0f32, 1.0])]);
        let state = a.state("opt");
        let q = Tensor::from_slice(&[1.0f32, 2.0]).set_requires_grad(true);
        let mut b = Adam::new(0.01, vec![("w".into(), q.shallow_clone())]);
        b.load_state("opt", |n| {
            state.iter().find(|(k, _)| k == n).map(|(_, t)| t)
        })
        .unwrap();
        assert_eq!(b.steps(), 1);
        // The next step moves both parameters by the same amount.
        let (p0, q0) = (p.detach().copy(), q.detach().copy());
        let g = Tensor::from_slice(&[0.3f32, -0.2]);
        a.step(&[g.shallow_clone()]);
        b.step(&[g]);
        let d = (p.detach() - p0) - (q.detach() - q0);
        assert!(d.abs().max().double_value(&[]) < 1e-9);
        let wrong = Tensor::from_slice(&[1.0f32, 2.0, 3.0]).set_requires_grad(true);
        let mut c = Adam::new(0.01, vec![("w".into(), wrong)]);
        let err = c
            .load_state("opt", |n| {
                state.iter().find(|(k, _)| k == n).map(|(_, t)| t)
            })
            .unwrap_err();
        assert!(err.to_string().contains("opt.exp_avg.w"), "{err}");
        let err = c.load_state("other", |_| None).unwrap_err();
        assert!(err.to_string().contains("other.steps"), "{err}");
    }
}
