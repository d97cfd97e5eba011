use tch::{Device, Kind, Tensor};

use super::*;
use crate::config::{CriticKind, Precision};
use crate::distributional::Support;
use crate::obs_shape::ObsShape;

/// DrQ-v2's pixel observations: 3 stacked 84×84 RGB frames.
const PIXELS: ObsShape = ObsShape::Pixels {
    stack: 3,
    height: 84,
    width: 84,
};

fn spec(obs: ObsShape, critic: CriticKind) -> AgentSpec {
    AgentSpec {
        obs,
        action_dim: 2,
        feature_dim: 16,
        hidden_dim: 32,
        critic,
        support: Support {
            v_min: 0.0,
            v_max: 10.0,
            atoms: 11,
        },
        lr: 1e-3,
        critic_tau: 0.01,
        stddev_clip: 0.3,
        precision: Precision::F32,
        mlp_precision: Precision::F32,
        channels_last: false,
        native_convs: false,
    }
}

fn state_batch(b: i64, reward: f32, discount: f32) -> Batch {
    tch::manual_seed(3);
    Batch {
        obs: Tensor::randn([b, 5], (Kind::Float, Device::Cpu)),
        action: Tensor::rand([b, 2], (Kind::Float, Device::Cpu)) * 2.0 - 1.0,
        reward: Tensor::full([b], reward as f64, (Kind::Float, Device::Cpu)),
        discount: Tensor::full([b], discount as f64, (Kind::Float, Device::Cpu)),
        next_obs: Tensor::randn([b, 5], (Kind::Float, Device::Cpu)),
        target_noise: Tensor::randn([b, 2], (Kind::Float, Device::Cpu)),
        actor_noise: Tensor::randn([b, 2], (Kind::Float, Device::Cpu)),
    }
}

fn max_abs(t: &Tensor) -> f64 {
    t.abs().max().double_value(&[])
}

#[test]
fn ema_moves_the_target_by_tau() {
    crate::test_threads();
    tch::manual_seed(1);
    let mut agent = Agent::new(
        spec(ObsShape::State { dim: 5 }, CriticKind::Distributional),
        Device::Cpu,
    );
    let before: Vec<Tensor> = sorted_params(&agent.target_vs)
        .iter()
        .map(|(_, t)| t.copy())
        .collect();
    tch::no_grad(|| {
        for (_, mut p) in sorted_params(&agent.critic_vs) {
            let _ = p.g_add_scalar_(1.0);
        }
    });
    agent.soft_update_target();
    for ((name, after), old) in sorted_params(&agent.target_vs).iter().zip(&before) {
        // Target and online started equal; online moved by +1, so the target moves by τ.
        let d = max_abs(&(after - old - 0.01));
        assert!(d < 1e-6, "{name}: off by {d}");
    }
}

#[test]
fn init_is_orthogonal_with_the_right_gains_and_zero_biases() {
    crate::test_threads();
    tch::manual_seed(2);
    let pix = PIXELS;
    let agent = Agent::new(spec(pix, CriticKind::Distributional), Device::Cpu);
    let eye = |n: i64| Tensor::eye(n, (Kind::Float, Device::Cpu));
    for (name, t) in agent.state_tensors() {
        if name.starts_with("opt.") || name.starts_with("agent.") || name.contains(".trunk.1.") {
            continue;
        }
        if name.ends_with("bias") {
            assert_eq!(max_abs(&t), 0.0, "{name} is not zero");
            continue;
        }
        if name.contains("convnet") {
            assert_eq!(t.dim(), 4, "{name} must be [out, in, 3, 3]");
        }
        // Bring every weight to PyTorch's [out, in·k·k] and check W Wᵀ or Wᵀ W.
        let mats: Vec<Tensor> = if name.contains("heads.") {
            (0..2).map(|k| t.get(k).tr()).collect()
        } else {
            vec![t.reshape([t.size()[0], -1])]
        };
        let gain2 = if name.contains("convnet") { 2.0 } else { 1.0 };
        for m in mats {
            let (rows, cols) = m.size2().unwrap();
            let gram = if rows <= cols {
                m.matmul(&m.tr())
            } else {
                m.tr().matmul(&m)
            };
            let d = max_abs(&(gram - eye(rows.min(cols)) * gain2));
            assert!(d < 1e-4, "{name} is not orthogonal with gain² {gain2}: {d}");
        }
    }
    assert_eq!(agent.policy.repr_dim(), 32 * 35 * 35);
}

#[test]
fn critic_learns_a_fixed_target_distributional_and_scalar() {
    crate::test_threads();
    for critic in [CriticKind::Distributional, CriticKind::Scalar] {
        tch::manual_seed(4);
        let mut agent = Agent::new(spec(ObsShape::State { dim: 5 }, critic), Device::Cpu);
        // Terminal transitions with reward 3: Q(x, a) → 3 for every sample.
        let batch = state_batch(32, 3.0, 0.0);
        let mut last = None;
        for _ in 0..400 {
            last = Some(agent.update(&batch, 0.2).unwrap().values().unwrap());
        }
        let v = last.unwrap();
        assert!(
            (v.target_mean - 3.0).abs() < 1e-5,
            "{critic:?}: target {}",
            v.target_mean
        );
        assert!(
            (v.q_mean - 3.0).abs() < 0.1,
            "{critic:?}: Q {} after 400 updates",
            v.q_mean
        );
        assert_eq!(agent.updates(), 400);
    }
}

#[test]
fn actor_climbs_the_critic() {
    crate::test_threads();
    tch::manual_seed(5);
    let mut agent = Agent::new(
        spec(ObsShape::State { dim: 5 }, CriticKind::Scalar),
        Device::Cpu,
    );
    // Reward equal to the first action component, terminal: the best action pushes a₀ → 1.
    let mut batch = state_batch(64, 0.0, 0.0);
    batch.reward = batch.action.select(1, 0).copy();
    for _ in 0..600 {
        agent.update(&batch, 0.1).unwrap();
    }
    let mu = agent.policy.act_mean(&batch.obs);
    let mean_a0 = mu.select(1, 0).mean(Kind::Float).double_value(&[]);
    assert!(mean_a0 > 0.8, "mean first action {mean_a0}");
}

#[test]
fn noisy_action_clips_noise_and_passes_gradient_through_the_clamp() {
    crate::test_threads();
    let mu = Tensor::from_slice(&[0.95f32, 0.0, -0.5]).set_requires_grad(true);
    let noise = Tensor::from_slice(&[1.0f32, -10.0, 0.5]);
    let a = noisy_action(&mu, &noise, 0.2, 0.3);
    let v: Vec<f32> = Vec::try_from(&a.detach()).unwrap();
    assert_eq!(v, vec![1.0, -0.3, -0.4]); // 0.95 + 0.2 clamps to 1; −2 clips to −0.3
    let g = Tensor::f_run_backward(&[a.sum(Kind::Float)], &[&mu], false, false).unwrap();
    let g: Vec<f32> = Vec::try_from(&g[0]).unwrap();
    assert_eq!(g, vec![1.0, 1.0, 1.0]);
}

#[test]
fn state_round_trip_gives_identical_next_updates() {
    crate::test_threads();
    tch::manual_seed(6);
    let pix = ObsShape::Pixels {
        stack: 3,
        height: 20,
        width: 20,
    };
    let s = spec(pix, CriticKind::Distributional);
    let mut a = Agent::new(s, Device::Cpu);
    let batch = Batch {
        obs: Tensor::randint(256, [4, 9, 20, 20], (Kind::Uint8, Device::Cpu)),
        action: Tensor::rand([4, 2], (Kind::Float, Device::Cpu)),
        reward: Tensor::rand([4], (Kind::Float, Device::Cpu)),
        discount: Tensor::full([4], 0.97, (Kind::Float, Device::Cpu)),
        next_obs: Tensor::randint(256, [4, 9, 20, 20], (Kind::Uint8, Device::Cpu)),
        target_noise: Tensor::randn([4, 2], (Kind::Float, Device::Cpu)),
        actor_noise: Tensor::randn([4, 2], (Kind::Float, Device::Cpu)),
    };
    a.update(&batch, 0.5).unwrap();
    let state = a.state_tensors();
    tch::manual_seed(99); // a different init, overwritten by the load
    let mut b = Agent::new(s, Device::Cpu);
    b.load_state(|n| state.iter().find(|(k, _)| k == n).map(|(_, t)| t))
        .unwrap();
    assert_eq!(b.updates(), 1);
    let va = a.update(&batch, 0.5).unwrap().values().unwrap();
    let vb = b.update(&batch, 0.5).unwrap().values().unwrap();
    assert_eq!(va, vb);
    for ((na, ta), (nb, tb)) in a.state_tensors().iter().zip(b.state_tensors().iter()) {
        assert_eq!(na, nb);
        assert_eq!(
            max_abs(&(ta.to_kind(Kind::Double) - tb.to_kind(Kind::Double))),
            0.0,
            "{na}"
        );
    }
    // A state for another shape is refused with the tensor's name.
    let other = Agent::new(
        spec(ObsShape::State { dim: 5 }, CriticKind::Distributional),
        Device::Cpu,
    );
    let small = other.state_tensors();
    let err = b
        .load_state(|n| small.iter().find(|(k, _)| k == n).map(|(_, t)| t))
        .unwrap_err();
    assert!(
        err.to_string().contains("encoder.convnet") || err.to_string().contains("trunk"),
        "{err}"
    );
}

#[test]
fn bf16_and_channels_last_encoders_match_f32() {
    crate::test_threads();
    tch::manual_seed(7);
    let pix = PIXELS;
    let base = Policy::new(spec(pix, CriticKind::Distributional), Device::Cpu);
    let obs = Tensor::randint(256, [3, 9, 84, 84], (Kind::Uint8, Device::Cpu));
    let h = tch::no_grad(|| base.encode(&obs));
    for (precision, channels_last, tol) in [
        (Precision::F32, true, 1e-4),
        (Precision::Bf16, false, 0.05),
        (Precision::Bf16, true, 0.05),
    ] {
        let mut s = spec(pix, CriticKind::Distributional);
        s.precision = precision;
        s.channels_last = channels_last;
        let mut p = Policy::new(s, Device::Cpu);
        p.load_snapshot(&base.snapshot()).unwrap();
        let h2 = tch::no_grad(|| p.encode(&obs));
        let rel = max_abs(&(&h2 - &h)) / max_abs(&h);
        assert!(
            rel < tol,
            "{precision:?} channels_last={channels_last}: relative error {rel}"
        );
        assert_eq!(h2.kind(), Kind::Float);
    }
}

#[test]
fn bf16_mlp_matches_f32_and_still_learns() {
    crate::test_threads();
    tch::manual_seed(8);
    let state = ObsShape::State { dim: 5 };
    let base = Agent::new(spec(state, CriticKind::Distributional), Device::Cpu);
    let mut s16 = spec(state, CriticKind::Distributional);
    s16.mlp_precision = Precision::Bf16;
    let mut half = Agent::new(s16, Device::Cpu);
    let weights = base.state_tensors();
    half.load_state(|n| weights.iter().find(|(k, _)| k == n).map(|(_, t)| t))
        .unwrap();
    let batch = state_batch(16, 1.0, 0.9);
    let mu = base.policy.act_mean(&batch.obs);
    let mu16 = half.policy.act_mean(&batch.obs);
    assert_eq!(mu16.kind(), Kind::Float);
    assert!(
        max_abs(&(&mu16 - &mu)) < 0.03,
        "actor outputs differ by {}",
        max_abs(&(&mu16 - &mu))
    );
    let q = tch::no_grad(|| base.critic_forward(&batch.obs, &batch.action));
    let q16 = tch::no_grad(|| half.critic_forward(&batch.obs, &batch.action));
    assert!(
        max_abs(&(&q16 - &q)) < 0.05,
        "critic logits differ by {}",
        max_abs(&(&q16 - &q))
    );
    // And it learns the fixed target as the f32 agent does.
    let target = state_batch(32, 3.0, 0.0);
    let mut last = None;
    for _ in 0..400 {
        last = Some(half.update(&target, 0.2).unwrap().values().unwrap());
    }
    let v = last.unwrap();
    assert!(
        (v.q_mean - 3.0).abs() < 0.15,
        "bf16 MLP: Q {} after 400 updates",
        v.q_mean
    );
}

/// Gives the policy's conv biases random values (they start at 0), so that conv 1's folded
/// bias is checked too.
fn randomise_conv_biases(policy: &Policy) {
    tch::no_grad(|| {
        for (name, mut t) in policy.named_weights() {
            if name.starts_with("encoder.") && name.ends_with(".bias") {
                let _ = t.uniform_(-0.2, 0.2);
            }
        }
    });
}

/// DrQ-v2's `Encoder.forward` written out in libtorch with the policy's weights: obs / 255 −
/// 0.5, then each conv followed by `then(i, y)` (its ReLU), flattened.
fn drqv2_encoder(policy: &Policy, obs: &Tensor, then: impl Fn(usize, Tensor) -> Tensor) -> Tensor {
    let weights = policy.named_weights();
    let w = |name: &str| {
        weights
            .iter()
            .find(|(k, _)| k == name)
            .map(|(_, t)| t.shallow_clone())
            .unwrap()
    };
    let mut x = obs.to_kind(Kind::Float) / 255.0 - 0.5;
    for (layer, (i, stride)) in [(0, 2), (2, 1), (4, 1), (6, 1)].into_iter().enumerate() {
        let weight = w(&format!("encoder.convnet.{i}.weight"));
        let bias = w(&format!("encoder.convnet.{i}.bias"));
        x = then(layer, x.conv2d(&weight, Some(&bias), [stride], [0], [1], 1));
    }
    x.reshape([obs.size()[0], -1])
}

#[test]
fn encoder_equals_drqv2_normalise_then_convolve() {
    crate::test_threads();
    tch::manual_seed(9);
    let pix = PIXELS;
    let policy = Policy::new(spec(pix, CriticKind::Distributional), Device::Cpu);
    let obs = Tensor::randint(256, [2, 9, 84, 84], (Kind::Uint8, Device::Cpu));
    // DrQ-v2's Encoder.forward written out: obs / 255 − 0.5, then conv + ReLU four times.
    randomise_conv_biases(&policy);
    let reference = drqv2_encoder(&policy, &obs, |_, y| y.relu());
    let ours = tch::no_grad(|| policy.encode(&obs));
    let d = max_abs(&(&ours - &reference)) / max_abs(&reference);
    assert!(d < 1e-5, "relative difference {d}");
}

#[test]
fn a_marked_update_reports_every_phase_in_order_and_equals_the_plain_update() {
    crate::test_threads();
    for critic in [CriticKind::Distributional, CriticKind::Scalar] {
        let s = spec(ObsShape::State { dim: 5 }, critic);
        let mut plain = Agent::new(s, Device::Cpu);
        // The same weights (libtorch's RNG is shared with tests running beside this one).
        let mut marked = Agent::new(s, Device::Cpu);
        let state = plain.state_tensors();
        marked
            .load_state(|n| state.iter().find(|(k, _)| k == n).map(|(_, t)| t))
            .unwrap();
        let batch = state_batch(8, 1.0, 0.9);
        let mut seen = Vec::new();
        let vm = marked
            .update_marked(&batch, 0.5, &mut |p| seen.push(p))
            .unwrap()
            .values()
            .unwrap();
        let vp = plain.update(&batch, 0.5).unwrap().values().unwrap();
        assert_eq!(seen, UPDATE_PHASES, "{critic:?}");
        assert_eq!(vm, vp, "{critic:?}");
    }
}

/// A pixel batch of `b` random frames and actions.
fn pixel_batch(b: i64) -> Batch {
    let opts = (Kind::Float, Device::Cpu);
    Batch {
        obs: Tensor::randint(256, [b, 9, 84, 84], (Kind::Uint8, Device::Cpu)),
        action: Tensor::rand([b, 2], opts) * 2.0 - 1.0,
        reward: Tensor::rand([b], opts),
        discount: Tensor::full([b], 0.99, opts),
        next_obs: Tensor::randint(256, [b, 9, 84, 84], (Kind::Uint8, Device::Cpu)),
        target_noise: Tensor::randn([b, 2], opts),
        actor_noise: Tensor::randn([b, 2], opts),
    }
}

#[test]
fn native_encoder_gradients_equal_autograds() {
    crate::test_threads();
    if !crate::nets::native_conv::available() {
        eprintln!("skipped: this CPU lacks AVX2 + FMA");
        return;
    }
    tch::manual_seed(10);
    let pix = PIXELS;
    let mut s = spec(pix, CriticKind::Distributional);
    s.native_convs = true;
    let native = Policy::new(s, Device::Cpu);
    randomise_conv_biases(&native);
    let obs = Tensor::randint(256, [4, 9, 84, 84], (Kind::Uint8, Device::Cpu));
    let (h, tape) = native.encode_for_update(&obs).unwrap();
    let tape = tape.unwrap();

    // The reference: DrQ-v2's encoder written out in libtorch, through autograd, with each
    // ReLU as the mask of the native forward's activations. Float rounding puts a few
    // pre-activations on the other side of zero in one forward or the other, and each such
    // unit moves a bias gradient (a sum over pixels) by up to a percent; the masks take the
    // same side in both.
    let nchw = |t: &Tensor| t.permute([0, 3, 1, 2]);
    let mut masks: Vec<Tensor> = tape.inputs[1..].iter().map(|x| nchw(x).gt(0.0)).collect();
    masks.push(nchw(&tape.last).gt(0.0));
    let reference = drqv2_encoder(&native, &obs, |i, y| y * &masks[i]);
    let d = max_abs(&(&h - &reference)) / max_abs(&reference);
    assert!(d < 1e-5, "h: relative difference {d}");
    assert_native_gradients(&native, &tape, &reference, &native, 1e-4);
}

/// The gradients `native` computes from `tape` for a random gradient of its output, against
/// autograd's through `reference` (an encoder output of `weights`' encoder): each f32 and
/// within `tolerance` of autograd's, relative to its largest element.
fn assert_native_gradients(
    native: &Policy,
    tape: &crate::nets::EncoderTape,
    reference: &Tensor,
    weights: &Policy,
    tolerance: f64,
) {
    let dh = Tensor::randn(reference.size(), (Kind::Float, Device::Cpu));
    let named = sorted_params(&weights.encoder_vs);
    let params: Vec<&Tensor> = named.iter().map(|(_, t)| t).collect();
    let want = Tensor::run_backward(&[(reference * &dh).sum(Kind::Float)], &params, false, false);
    let names = named.iter().map(|(n, _)| n.as_str());
    let got = native.encoder_grads(tape, &dh, names).unwrap();
    for (((name, _), g), w) in named.iter().zip(&got).zip(&want) {
        assert_eq!(g.kind(), Kind::Float, "{name}");
        let d = max_abs(&(g - w)) / max_abs(w);
        assert!(d < tolerance, "{name}: relative difference {d}");
    }
}

#[test]
fn native_bf16_encoder_gradients_equal_libtorchs_bf16_autograd() {
    crate::test_threads();
    if !crate::nets::native_conv::bf16::available() {
        eprintln!("skipped: this CPU lacks AVX-512F + AVX512-BF16");
        return;
    }
    tch::manual_seed(12);
    let mut s = spec(PIXELS, CriticKind::Distributional);
    s.precision = Precision::Bf16;
    s.channels_last = true;
    let torch = Policy::new(s, Device::Cpu);
    randomise_conv_biases(&torch);
    s.native_convs = true;
    let native = Policy::new(s, Device::Cpu);
    tch::no_grad(|| {
        for ((_, mut to), (_, from)) in native
            .named_weights()
            .into_iter()
            .zip(torch.named_weights())
        {
            to.copy_(&from);
        }
    });
    let obs = Tensor::randint(256, [4, 9, 84, 84], (Kind::Uint8, Device::Cpu));
    let (h, tape) = native.encode_for_update(&obs).unwrap();
    let tape = tape.unwrap();
    let (reference, none) = torch.encode_for_update(&obs).unwrap();
    assert!(none.is_none());
    // The same libtorch forwards, with and without autograd.
    assert!(h.equal(&reference.detach()), "h differs");
    // libtorch rounds each weight gradient to bf16 (2⁻⁹ relative); the native kernels keep
    // their f32 sums: beyond that rounding the two must agree.
    assert_native_gradients(&native, &tape, &reference, &torch, 1e-2);
}

#[test]
fn native_encoder_updates_as_libtorchs_does() {
    crate::test_threads();
    if !crate::nets::native_conv::available() {
        return;
    }
    tch::manual_seed(11);
    let pix = PIXELS;
    let mut torch_agent = Agent::new(spec(pix, CriticKind::Distributional), Device::Cpu);
    let mut s = spec(pix, CriticKind::Distributional);
    s.native_convs = true;
    let mut native = Agent::new(s, Device::Cpu);
    // Copies: the state's tensors are the live weights.
    let state: Vec<(String, Tensor)> = torch_agent
        .state_tensors()
        .into_iter()
        .map(|(k, t)| (k, t.copy()))
        .collect();
    native
        .load_state(|n| state.iter().find(|(k, _)| k == n).map(|(_, t)| t))
        .unwrap();
    let batch = pixel_batch(8);
    let close = |x: f64, y: f64| (x - y).abs() <= 1e-4 * x.abs().max(1.0);
    for update in 0..3 {
        let a = torch_agent.update(&batch, 0.3).unwrap().values().unwrap();
        let b = native.update(&batch, 0.3).unwrap().values().unwrap();
        assert!(
            close(a.critic_loss, b.critic_loss) && close(a.q_mean, b.q_mean),
            "update {update}: libtorch {a:?}, native {b:?}"
        );
        if update > 0 {
            continue;
        }
        // Adam's first step moves each weight by ≈ lr · sign(gradient): the two encoders
        // must have taken the same step almost everywhere. Float rounding flips a few
        // elements (a pre-activation on the other side of zero in one forward, a gradient
        // near zero); gradients in the wrong slots would flip half.
        let (wa, wb) = (
            torch_agent.policy.named_weights(),
            native.policy.named_weights(),
        );
        for ((name, x), (_, y)) in wa.iter().zip(&wb) {
            let start = &state.iter().find(|(k, _)| k == name).unwrap().1;
            let moved = (x - start)
                .abs()
                .gt(0.5e-3)
                .sum(Kind::Int64)
                .int64_value(&[]);
            let differ = (x - y).abs().gt(0.5e-3).sum(Kind::Int64).int64_value(&[]);
            let n = x.numel() as i64;
            assert!(
                moved > n / 2 || !name.starts_with("encoder."),
                "{name}: {moved} of {n} moved"
            );
            assert!(
                differ <= (n / 100).max(2),
                "{name}: {differ} of {n} stepped otherwise"
            );
        }
    }
}
