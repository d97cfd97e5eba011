use tch::{Device, Kind, Tensor};

use super::*;
use crate::rng::Rng;

fn to_vec2(t: &Tensor) -> Vec<Vec<f64>> {
    let t = t.to_kind(Kind::Double);
    let (rows, cols) = t.size2().unwrap();
    (0..rows)
        .map(|r| (0..cols).map(|c| t.double_value(&[r, c])).collect())
        .collect()
}

/// The textbook per-sample projection in f64 loops, with the integer case written out.
fn brute_force(
    support: Support,
    probs: &[Vec<f64>],
    reward: &[f64],
    discount: &[f64],
) -> Vec<Vec<f64>> {
    let n = support.atoms as usize;
    let dz = support.delta();
    probs
        .iter()
        .enumerate()
        .map(|(s, p)| {
            let mut m = vec![0.0; n];
            for (j, &pj) in p.iter().enumerate() {
                let z = support.v_min + j as f64 * dz;
                let tz = (reward[s] + discount[s] * z).clamp(support.v_min, support.v_max);
                let b = (tz - support.v_min) / dz;
                let (l, u) = (b.floor() as usize, b.ceil() as usize);
                if l == u {
                    m[l] += pj;
                } else {
                    m[l] += pj * (u as f64 - b);
                    m[u] += pj * (b - l as f64);
                }
            }
            m
        })
        .collect()
}

fn random_case(support: Support, batch: usize, seed: u64) -> (Tensor, Vec<f64>, Vec<f64>) {
    let mut rng = Rng::new(seed);
    let n = support.atoms as usize;
    let logits: Vec<f32> = (0..batch * n)
        .map(|_| (3.0 * rng.normal()) as f32)
        .collect();
    let probs = Tensor::from_slice(&logits)
        .view([batch as i64, n as i64])
        .softmax(-1, Kind::Float);
    // Rewards well outside the support on both sides, discounts across [0, 1].
    let reward: Vec<f64> = (0..batch)
        .map(|_| rng.uniform_range(-60.0, 260.0))
        .collect();
    let discount: Vec<f64> = (0..batch).map(|_| rng.uniform()).collect();
    (probs, reward, discount)
}

fn project_f64(support: Support, probs: &Tensor, reward: &[f64], discount: &[f64]) -> Tensor {
    let atoms = support.values(Device::Cpu);
    let r = Tensor::from_slice(reward).to_kind(Kind::Float);
    let d = Tensor::from_slice(discount).to_kind(Kind::Float);
    support.project(probs, &r, &d, &atoms)
}

#[test]
fn projection_equals_brute_force_reference_on_random_inputs() {
    crate::test_threads();
    for (seed, support) in [
        (
            1,
            Support {
                v_min: 0.0,
                v_max: 200.0,
                atoms: 51,
            },
        ),
        (
            2,
            Support {
                v_min: -10.0,
                v_max: 10.0,
                atoms: 11,
            },
        ),
        (
            3,
            Support {
                v_min: -5.0,
                v_max: 300.0,
                atoms: 101,
            },
        ),
    ] {
        let (probs, reward, discount) = random_case(support, 128, seed);
        let got = to_vec2(&project_f64(support, &probs, &reward, &discount));
        let want = brute_force(support, &to_vec2(&probs), &reward, &discount);
        for (s, (g, w)) in got.iter().zip(&want).enumerate() {
            for (i, (a, b)) in g.iter().zip(w).enumerate() {
                assert!(
                    (a - b).abs() < 2e-5,
                    "support {support:?} sample {s} atom {i}: {a} vs {b}"
                );
            }
        }
    }
}

#[test]
fn projected_rows_sum_to_one() {
    crate::test_threads();
    let support = Support {
        v_min: 0.0,
        v_max: 200.0,
        atoms: 51,
    };
    let (probs, reward, discount) = random_case(support, 512, 4);
    let rows =
        project_f64(support, &probs, &reward, &discount).sum_dim_intlist(-1, false, Kind::Double);
    let worst = (rows - 1.0).abs().max().double_value(&[]);
    assert!(worst < 1e-5, "a row sums to 1 ± {worst}");
}

#[test]
fn integer_positions_keep_their_mass() {
    crate::test_threads();
    // Δ = 1 and a reward of exactly 2 with γ_n = 1: every b is an integer (l == u). The mass of
    // atom i moves to atom i + 2; the top three atoms all land on v_max.
    let support = Support {
        v_min: 0.0,
        v_max: 10.0,
        atoms: 11,
    };
    let p: Vec<f32> = (1..=11).map(|i| i as f32 / 66.0).collect();
    let probs = Tensor::from_slice(&p).view([1, 11]);
    let got = to_vec2(&project_f64(support, &probs, &[2.0], &[1.0]))[0].clone();
    let mut want = vec![0.0; 11];
    for (i, &pi) in p.iter().enumerate() {
        want[(i + 2).min(10)] += pi as f64;
    }
    for (i, (a, b)) in got.iter().zip(&want).enumerate() {
        assert!((a - b).abs() < 1e-7, "atom {i}: {a} vs {b}");
    }
    // Zero reward, γ_n = 1: the identity, also all-integer.
    let same = to_vec2(&project_f64(support, &probs, &[0.0], &[1.0]))[0].clone();
    for (a, &b) in same.iter().zip(&p) {
        assert!((a - b as f64).abs() < 1e-7);
    }
}

#[test]
fn clipping_at_both_ends() {
    crate::test_threads();
    let support = Support {
        v_min: 0.0,
        v_max: 200.0,
        atoms: 51,
    };
    let (probs, _, _) = random_case(support, 2, 5);
    let got = to_vec2(&project_f64(
        support,
        &probs,
        &[-1000.0, 1000.0],
        &[0.99, 0.99],
    ));
    assert!(
        (got[0][0] - 1.0).abs() < 1e-6,
        "all mass at v_min: {:?}",
        &got[0][..3]
    );
    assert!(
        (got[1][50] - 1.0).abs() < 1e-6,
        "all mass at v_max: {:?}",
        &got[1][48..]
    );
    // Terminal-like γ_n = 0 with a reward between atoms: split between its two neighbours.
    let mid = to_vec2(&project_f64(support, &probs, &[5.0], &[0.0]))[0].clone();
    assert!(
        (mid[1] - 0.75).abs() < 1e-6 && (mid[2] - 0.25).abs() < 1e-6,
        "{:?}",
        &mid[..4]
    );
}

#[test]
fn target_takes_the_head_with_the_lower_mean_per_sample() {
    crate::test_threads();
    let atoms = Tensor::from_slice(&[0.0f32, 1.0, 2.0]);
    // Sample 0: head 0 mean 0.5, head 1 mean 1.5 → head 0. Sample 1: head 0 mean 1.9, head 1
    // mean 1.0 → head 1. Batch means (1.2 vs 1.25) would pick head 0 for both.
    let h0 = [[0.5f32, 0.5, 0.0], [0.0, 0.1, 0.9]];
    let h1 = [[0.0f32, 0.5, 0.5], [0.25, 0.5, 0.25]];
    let flat: Vec<f32> = h0.iter().chain(h1.iter()).flatten().copied().collect();
    let probs = Tensor::from_slice(&flat).view([2, 2, 3]);
    let chosen = to_vec2(&lower_mean_head(&probs, &atoms));
    assert_eq!(chosen[0], vec![0.5, 0.5, 0.0]);
    assert_eq!(chosen[1], vec![0.25, 0.5, 0.25]);
}

#[test]
fn actor_loss_takes_the_min_per_sample() {
    crate::test_threads();
    // Per-sample min: (1 + 0)/2 = 0.5. Min over batch means would give min(2, 1.5) = 1.5.
    let q = Tensor::from_slice(&[1.0f32, 3.0, 2.0, 0.0]).view([2, 2]);
    assert!((actor_loss(&q).double_value(&[]) + 0.5).abs() < 1e-7);
}

#[test]
fn critic_loss_is_the_summed_cross_entropy() {
    crate::test_threads();
    let logits = Tensor::from_slice(&[0.0f32, 0.0, 1.0, 0.0]).view([2, 1, 2]);
    let target = Tensor::from_slice(&[1.0f32, 0.0]).view([1, 2]);
    // Head 0: −log(1/2); head 1: −log(e/(e+1)).
    let want = 2f64.ln() + (1.0 + (-1f64).exp()).ln();
    assert!((critic_loss(&logits, &target).double_value(&[]) - want).abs() < 1e-6);
}
