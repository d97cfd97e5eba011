//! The arithmetic of one update, counted from the networks' shapes and the passes
//! [`super::Agent::update_marked`] makes (2 floating-point operations per multiply-add): the
//! yardstick `trainer-lab profile-update` holds the update's time against, as a share of the same
//! run's matmul peaks. Elementwise work (ReLUs, LayerNorms, casts, Adam, the C51 projection) is
//! left out: it is memory traffic, not FLOPs, and under 1 % of them.

use super::spec::AgentSpec;
use crate::nets::{conv_layers, HEADS};
use crate::obs_shape::ObsShape;

/// GFLOP of one update, by part.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UpdateWork {
    /// The encoder's convolutions: two forwards (the batch, with grad; its next observations,
    /// without) and the first one's backward (input and weights; conv 1's weights only: no
    /// gradient flows to the observation).
    pub encoder: f64,
    /// The actor's and the critic's trunk Linear(repr → feature): five forwards (actor and
    /// target critic on the next observations, the critic, actor and critic again for the
    /// actor's loss) and three backward halves (the critic's input and weights, the actor's
    /// weights: its input is detached).
    pub trunks: f64,
    /// The actor's MLP (two forwards; the actor loss's backward, input and weights) and the
    /// critic's heads (three forwards; the critic loss's backward, input and weights; the
    /// actor loss's through them to the action, inputs only).
    pub mlps: f64,
}

impl UpdateWork {
    /// All of it.
    pub fn total(&self) -> f64 {
        self.encoder + self.trunks + self.mlps
    }
}

/// The work of one update of an agent of `spec` on a batch of `batch`.
pub fn update_work(spec: &AgentSpec, batch: i64) -> UpdateWork {
    let giga = 1e-9;
    // One forward of a Linear(in → out) over the batch.
    let linear = |inputs: i64, outputs: i64| 2.0 * (batch * inputs * outputs) as f64 * giga;
    let (encoder, repr) = match spec.obs {
        ObsShape::Pixels { height, width, .. } => {
            let channels = spec.obs.dims()[0] as i64;
            let convs = conv_layers(channels, height as i64, width as i64);
            let forward: f64 = convs.iter().map(|c| c.forward_flops(batch)).sum();
            let first = convs.first().map_or(0.0, |c| c.forward_flops(batch));
            let backward = first + 2.0 * (forward - first);
            let repr = convs.last().map_or(0, |c| c.out_len());
            ((2.0 * forward + backward) * giga, repr)
        }
        // No encoder: the trunks take the state.
        ObsShape::State { dim } => (0.0, dim as i64),
    };
    let (f, h, a) = (spec.feature_dim, spec.hidden_dim, spec.action_dim);
    let actor = linear(f, h) + linear(h, h) + linear(h, a);
    let heads = HEADS as f64 * (linear(f + a, h) + linear(h, h) + linear(h, spec.critic_outputs()));
    UpdateWork {
        encoder,
        trunks: 8.0 * linear(repr, f),
        mlps: 4.0 * actor + 6.0 * heads,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{Config, UserLayers};

    #[test]
    fn the_default_pixel_update_is_about_100_gflop_and_counted_by_hand() {
        let config = Config::resolve(&UserLayers {
            sets: vec!["obs=pixels".into()],
            ..Default::default()
        })
        .unwrap();
        let obs = ObsShape::Pixels {
            stack: 3,
            height: 84,
            width: 84,
        };
        let spec = AgentSpec::from_config(&config, obs, 1);
        let w = update_work(&spec, 256);
        // Convs 9→32 s2 to 41², then 32→32 to 39², 37², 35²: 2·256·side²·32·c_in·9 each.
        let conv = |side: f64, c_in: f64| 2.0 * 256.0 * side * side * 32.0 * c_in * 9.0 / 1e9;
        let fwd = conv(41.0, 9.0) + conv(39.0, 32.0) + conv(37.0, 32.0) + conv(35.0, 32.0);
        let bwd = conv(41.0, 9.0) + 2.0 * (fwd - conv(41.0, 9.0));
        assert!((w.encoder - (2.0 * fwd + bwd)).abs() < 1e-9);
        assert!((w.encoder - 84.36).abs() < 0.01, "{w:?}");
        // Trunks: 8 × 2·256·39200·50.
        assert!((w.trunks - 8.0 * 2.0 * 256.0 * 39200.0 * 50.0 / 1e9).abs() < 1e-9);
        // The 1024-wide MLPs: ≈ 9 GFLOP (51 atoms, one action).
        assert!((9.0..9.6).contains(&w.mlps), "{w:?}");
        assert!((100.0..103.0).contains(&w.total()), "{w:?}");
        // Twice the batch, twice the work.
        let w2 = update_work(&spec, 512);
        assert!((w2.total() - 2.0 * w.total()).abs() < 1e-9);
    }
}
