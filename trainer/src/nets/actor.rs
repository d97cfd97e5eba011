//! The actor: trunk Linear → LayerNorm → Tanh, then Linear ReLU Linear ReLU Linear, μ = tanh.

use tch::nn::Path;
use tch::{Kind, Tensor};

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
    /// Compute kind of the Linear layers (f32, or bf16 autocast-style).
    kind: Kind,
}

impl Actor {
    /// Registers `trunk.{0,1}.*` and `policy.{0,2,4}.*` (PyTorch's `nn.Sequential` indices).
    pub fn new(
        path: &Path,
        repr_dim: i64,
        action_dim: i64,
        feature_dim: i64,
        hidden_dim: i64,
        kind: Kind,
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
            kind,
        }
    }

    /// μ(h) in [-1, 1], `f32[B, A]`. LayerNorm and the output tanh run in f32.
    pub fn mean(&self, h: &Tensor) -> Tensor {
        let k = self.kind;
        let x = self.trunk.forward_in(h, k).to_kind(Kind::Float);
        let x = self.norm.forward(&x).tanh();
        let x = self.policy[0].forward_in(&x, k).relu();
        let x = self.policy[1].forward_in(&x, k).relu();
        self.policy[2].forward_in(&x, k).to_kind(Kind::Float).tanh()
    }
}
