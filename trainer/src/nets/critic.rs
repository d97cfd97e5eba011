//! The double critic: its own trunk (Linear → LayerNorm → Tanh) and two heads
//! Linear(feature+A → hidden) ReLU Linear(hidden → hidden) ReLU Linear(hidden → out), computed
//! together as batched matmuls. `out` is the number of atoms (distributional) or 1 (scalar).

use tch::nn::Path;
use tch::{Kind, Tensor};

use super::layers::{LayerNorm, Linear, ParallelLinear};

/// Number of critic heads (double Q).
pub const HEADS: i64 = 2;

/// The critic.
#[derive(Debug)]
pub struct Critic {
    /// `trunk.0`.
    pub trunk: Linear,
    /// `trunk.1`.
    pub norm: LayerNorm,
    /// `heads.0`, `heads.2`, `heads.4`.
    pub heads: [ParallelLinear; 3],
    /// Compute kind of the Linear layers (f32, or bf16 autocast-style).
    kind: Kind,
}

impl Critic {
    /// Registers `trunk.{0,1}.*` and `heads.{0,2,4}.*`.
    pub fn new(
        path: &Path,
        repr_dim: i64,
        action_dim: i64,
        feature_dim: i64,
        hidden_dim: i64,
        outputs: i64,
        kind: Kind,
    ) -> Self {
        let trunk = path / "trunk";
        let heads = path / "heads";
        Self {
            trunk: Linear::new(&trunk, "0", repr_dim, feature_dim),
            norm: LayerNorm::new(&trunk, "1", feature_dim),
            heads: [
                ParallelLinear::new(&heads, "0", HEADS, feature_dim + action_dim, hidden_dim),
                ParallelLinear::new(&heads, "2", HEADS, hidden_dim, hidden_dim),
                ParallelLinear::new(&heads, "4", HEADS, hidden_dim, outputs),
            ],
            kind,
        }
    }

    /// Head outputs `f32[K, B, out]` at encoded observations `h: [B, repr]` and actions
    /// `[B, A]`. LayerNorm runs in f32 and the outputs are returned in f32 (softmax and losses
    /// stay f32).
    pub fn forward(&self, h: &Tensor, action: &Tensor) -> Tensor {
        let k = self.kind;
        let x = self.trunk.forward_in(h, k).to_kind(Kind::Float);
        let x = self.norm.forward(&x).tanh();
        let x = Tensor::cat(&[&x, action], 1);
        let x = self.heads[0].forward_in(&x, k).relu();
        let x = self.heads[1].forward_in(&x, k).relu();
        self.heads[2].forward_in(&x, k).to_kind(Kind::Float)
    }
}
