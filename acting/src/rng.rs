//! A small, seedable, serialisable random number generator: `rand_xoshiro`'s xoshiro256++
//! seeded by SplitMix64, with the draws training needs.
//!
//! Every random draw of training that must survive a checkpoint (replay sampling, augmentation
//! shifts, exploration and target-policy noise) comes from one of these, so its whole state is
//! four `u64`s that a checkpoint stores (as `{"s": [..]}`) and a resume restores exactly.

use rand_core::{RngCore, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use serde::{Deserialize, Serialize};

/// xoshiro256++ (Blackman & Vigna, 2019): fast, 256-bit state, passes BigCrush.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Rng(Xoshiro256PlusPlus);

impl Rng {
    /// A generator seeded from `seed` through SplitMix64 (the seeding xoshiro's authors
    /// recommend); distinct seeds give independent-looking streams.
    pub fn new(seed: u64) -> Self {
        Rng(Xoshiro256PlusPlus::seed_from_u64(seed))
    }

    /// A generator for sub-stream `stream` of `seed` (e.g. one per actor thread).
    pub fn for_stream(seed: u64, stream: u64) -> Self {
        let mixed = seed ^ stream.wrapping_mul(0xd1b5_4a32_d192_ed03);
        // One SplitMix64 step over the mixed seed, then the usual seeding.
        let mut z = mixed.wrapping_add(0x9e37_79b9_7f4a_7c15);
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        Self::new(z ^ (z >> 31))
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0.next_u64()
    }

    /// Uniform in [0, 1) with 53 random bits.
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in [lo, hi).
    pub fn uniform_range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }

    /// Uniform integer in [0, n) without modulo bias (Lemire's multiply-shift with rejection).
    /// `n` must be positive; `below(0)` returns 0.
    pub fn below(&mut self, n: u64) -> u64 {
        if n == 0 {
            return 0;
        }
        let threshold = n.wrapping_neg() % n;
        loop {
            let m = (self.next_u64() as u128) * (n as u128);
            if (m as u64) >= threshold {
                return (m >> 64) as u64;
            }
        }
    }

    /// Standard normal draw (Box–Muller; one of the pair is used so the state stays 4 words).
    pub fn normal(&mut self) -> f64 {
        // 1 - uniform() is in (0, 1], so the log is finite.
        let u1 = 1.0 - self.uniform();
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    /// Fills `out` with standard normal draws.
    pub fn fill_normal(&mut self, out: &mut [f32]) {
        for x in out {
            *x = self.normal() as f32;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn xoshiro_matches_reference_algorithm_output() {
        // Reference values of the published C code with state {1, 2, 3, 4}; the state is read
        // as checkpoints store it, so checkpoints written before rand_xoshiro still resume.
        let mut r: Rng = serde_json::from_str(r#"{"s":[1,2,3,4]}"#).unwrap();
        assert_eq!(r.next_u64(), 41_943_041);
        assert_eq!(r.next_u64(), 58_720_359);
        assert_eq!(r.next_u64(), 3_588_806_011_781_223);
    }

    #[test]
    fn seeding_gives_the_streams_of_the_hand_written_generator() {
        // The first draws of the generator this crate had before rand_xoshiro (SplitMix64
        // seeding, xoshiro256++), computed independently: runs resumed across the change and
        // seeds in the docs keep their meaning.
        let mut r = Rng::new(7);
        assert_eq!(
            [r.next_u64(), r.next_u64(), r.next_u64()],
            [
                1_021_219_803_524_665_661,
                3_174_977_118_032_272_916,
                13_236_943_193_235_544_178
            ]
        );
        let mut s = Rng::for_stream(1, 2);
        assert_eq!(
            [s.next_u64(), s.next_u64()],
            [18_319_689_590_593_648_035, 9_222_206_139_963_618_077]
        );
    }

    #[test]
    fn uniform_and_below_stay_in_range_and_cover_it() {
        let mut r = Rng::new(7);
        let mut seen = [0usize; 9];
        for _ in 0..9000 {
            let u = r.uniform();
            assert!((0.0..1.0).contains(&u));
            seen[r.below(9) as usize] += 1;
        }
        // Each of 9 values expected 1000 times; 5 sigma is about 150.
        for (v, &count) in seen.iter().enumerate() {
            assert!(
                (850..1150).contains(&count),
                "value {v} drawn {count} times"
            );
        }
    }

    #[test]
    fn normal_has_unit_moments() {
        let mut r = Rng::new(11);
        let n = 200_000;
        let xs: Vec<f64> = (0..n).map(|_| r.normal()).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(mean.abs() < 0.01, "mean {mean}");
        assert!((var - 1.0).abs() < 0.02, "variance {var}");
    }

    #[test]
    fn streams_differ_and_state_round_trips() {
        let a = Rng::for_stream(1, 0).next_u64();
        let b = Rng::for_stream(1, 1).next_u64();
        assert_ne!(a, b);
        let mut r = Rng::new(3);
        r.next_u64();
        let saved = r.clone();
        let text = serde_json::to_string(&saved).unwrap();
        let mut restored: Rng = serde_json::from_str(&text).unwrap();
        assert_eq!(r.next_u64(), restored.next_u64());
    }
}
