//! The MT19937 Mersenne Twister exactly as numpy's legacy `RandomState` runs it
//! (`numpy/random/src/mt19937/mt19937.c`): Matsumoto–Nishimura `init_genrand` seeding, the
//! block regeneration of all 624 words at once, and the standard tempering.

/// Number of 32-bit words in the state (`RK_STATE_LEN` in numpy).
pub const STATE_LEN: usize = 624;
const SHIFT_M: usize = 397;
const MATRIX_A: u32 = 0x9908_b0df;
const UPPER_MASK: u32 = 0x8000_0000;
const LOWER_MASK: u32 = 0x7fff_ffff;

/// The raw generator state: the key words and the read position (`pos == 624` means the next
/// draw regenerates the block first), as in numpy's `get_state()[1:3]`. The 2.5 KB key lives
/// on the heap so that generators (and the environments holding them) stay cheap to move.
#[derive(Clone, PartialEq, Eq)]
pub struct Mt19937 {
    pub(crate) key: Box<[u32; STATE_LEN]>,
    pub(crate) pos: usize,
}

impl std::fmt::Debug for Mt19937 {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // 624 words are noise in a debug print; the head and the position identify a state.
        f.debug_struct("Mt19937")
            .field("key[..4]", &&self.key[..4])
            .field("pos", &self.pos)
            .finish()
    }
}

impl Mt19937 {
    /// `mt19937_seed(state, seed)`: the reference `init_genrand`.
    pub fn new(seed: u32) -> Self {
        let mut key = Box::new([0u32; STATE_LEN]);
        let mut s = seed;
        for (i, word) in key.iter_mut().enumerate() {
            *word = s;
            // i + 1 < 625, so the cast is lossless.
            s = 1_812_433_253u32
                .wrapping_mul(s ^ (s >> 30))
                .wrapping_add(i as u32 + 1);
        }
        Mt19937 {
            key,
            pos: STATE_LEN,
        }
    }

    /// Regenerates the whole block (`mt19937_gen`).
    fn generate(&mut self) {
        let k = &mut self.key;
        let twist = |upper: u32, lower: u32, far: u32| {
            let y = (upper & UPPER_MASK) | (lower & LOWER_MASK);
            far ^ (y >> 1) ^ (0u32.wrapping_sub(y & 1) & MATRIX_A)
        };
        for i in 0..STATE_LEN - SHIFT_M {
            k[i] = twist(k[i], k[i + 1], k[i + SHIFT_M]);
        }
        for i in STATE_LEN - SHIFT_M..STATE_LEN - 1 {
            k[i] = twist(k[i], k[i + 1], k[i + SHIFT_M - STATE_LEN]);
        }
        k[STATE_LEN - 1] = twist(k[STATE_LEN - 1], k[0], k[SHIFT_M - 1]);
        self.pos = 0;
    }

    /// The next tempered 32-bit word (`mt19937_next`).
    pub fn next_u32(&mut self) -> u32 {
        if self.pos >= STATE_LEN {
            self.generate();
        }
        let mut y = self.key[self.pos];
        self.pos += 1;
        y ^= y >> 11;
        y ^= (y << 7) & 0x9d2c_5680;
        y ^= (y << 15) & 0xefc6_0000;
        y ^= y >> 18;
        y
    }

    /// Two words, high first (numpy's `mt19937_next64`).
    pub fn next_u64(&mut self) -> u64 {
        let hi = u64::from(self.next_u32());
        let lo = u64::from(self.next_u32());
        (hi << 32) | lo
    }

    /// A double in [0, 1) with 53 random bits: `(a >> 5) * 2^26 + (b >> 6)` over `2^53`
    /// (`mt19937_next_double`, the same as the original `genrand_res53`).
    pub fn next_f64(&mut self) -> f64 {
        let a = f64::from(self.next_u32() >> 5);
        let b = f64::from(self.next_u32() >> 6);
        (a * 67_108_864.0 + b) / 9_007_199_254_740_992.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The first outputs for seed 5489, the reference implementation's default seed
    /// (`mt19937ar.c` test vector; also `std::mt19937` in C++, whose 10000th output is
    /// 4123659995 by the C++ standard).
    #[test]
    fn matches_the_reference_implementation() {
        let mut mt = Mt19937::new(5489);
        assert_eq!(mt.next_u32(), 3_499_211_612);
        assert_eq!(mt.next_u32(), 581_869_302);
        assert_eq!(mt.next_u32(), 3_890_346_734);
        let mut mt = Mt19937::new(5489);
        let last = (0..10_000).map(|_| mt.next_u32()).last();
        assert_eq!(last, Some(4_123_659_995));
    }
}
