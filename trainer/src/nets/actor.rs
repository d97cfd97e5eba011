//! The actor: trunk Linear → LayerNorm → Tanh, then Linear ReLU Linear ReLU Linear, μ = tanh.

use tch::nn::Path;
use tch::Tensor;

use super::layers::{LayerNorm, Linear};

/// The deterministic policy μ(h).
#[derive(Debug)]
pub struct Actor {
    /// `trunk.0`: repr → feature.
    pub trunk: Linear,
    /// `trunk.1`.
    pub norm: LayerNorm,
    /// `policy.0`, `policy.2`, `policy.4`.
    pub policy: [Linear; 3],
}

impl Actor {
    /// Registers `trunk.{0,1}.*` and `policy.{0,2,4}.*` (PyTorch's `nn.Sequential` indices).
    pub fn new(
        path: &Path,
        repr_dim: i64,
        action_dim: i64,
        feature_dim: i64,
        hidden_dim: i64,
    ) -> Self {
        let trunk = path / "trunk";
        let policy = path / "policy";
        Self {
            trunk: Linear::new(&trunk, "0", repr_dim, feature_dim),
            norm: LayerNorm::new(&trunk, "1", feature_dim),
            policy: [
                Linear::new(&policy, "0", feature_dim, hidden_dim),
                Linear::new(&policy, "2", hidden_dim, hidden_dim),
                Linear::new(&policy, "4", hidden_dim, action_dim),
            ],
        }
    }

    /// μ(h) in [-1, 1], `[B, A]`.
    pub fn mean(&self, h: &Tensor) -> Tensor {
        let x = self.norm.forward(&self.trunk.forward(h)).tanh();
        let x = self.policy[0].forward(&x).relu();
        let x = self.policy[1].forward(&x).relu();
        self.policy[2].forward(&x).tanh()
    }
}
