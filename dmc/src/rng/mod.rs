//! numpy's legacy `np.random.RandomState`, bit for bit, in pure Rust.
//!
//! dm_control seeds every task with `np.random.RandomState(seed)` and draws its reset
//! randomisation from it, so reproducing dm_control's initial states means reproducing that
//! generator exactly: MT19937 seeded by `init_genrand`, 53-bit doubles from two words, the
//! legacy polar Box–Muller Gaussian that caches its second value, and numpy's formulas for
//! `uniform`, `randint` and `choice`. Every method names the numpy call it mirrors and
//! consumes the same words from the stream in the same order, so calls can be interleaved in
//! any order and still agree with numpy. `tests/rng.rs` checks this against reference values
//! produced by numpy itself.
//!
//! ```
//! use dmc::rng::RandomState;
//! // np.random.RandomState(0).random_sample() == 0.5488135039273248
//! let mut rng = RandomState::new(0);
//! assert_eq!(rng.random_sample(), 0.5488135039273248);
//! ```

mod choice;
mod distributions;
mod integers;
mod mt19937;

pub use mt19937::STATE_LEN;

use mt19937::Mt19937;

/// What a `RandomState` call can reject; the messages follow numpy's where numpy has one.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RngError {
    /// numpy's legacy seeding takes integers in `[0, 2^32 - 1]` only.
    #[error("seed {0} is out of range: numpy's RandomState takes seeds between 0 and 2**32 - 1 (pass a u32)")]
    SeedOutOfRange(i128),
    /// `uniform(low, high)` needs a finite `high - low`.
    #[error("uniform range is not finite (low {low}, high {high}): both bounds must be finite and high - low must not overflow")]
    NonFiniteRange {
        /// The lower bound given.
        low: f64,
        /// The upper bound given.
        high: f64,
    },
    /// Element-wise calls need bounds of the same length.
    #[error("{what}: lengths differ ({left} vs {right}); give one value per element")]
    LengthMismatch {
        /// Which call and which arguments.
        what: &'static str,
        /// Length of the first argument.
        left: usize,
        /// Length of the second argument.
        right: usize,
    },
    /// `normal(loc, scale)` needs `scale >= 0` (numpy also rejects `-0.0`).
    #[error("normal: scale < 0 (got {0}); the standard deviation must be non-negative")]
    NegativeScale(f64),
    /// `randint(low, high)` needs `low < high`.
    #[error(
        "randint: low >= high (low {low}, high {high}); the interval [low, high) must not be empty"
    )]
    EmptyInterval {
        /// The inclusive lower bound.
        low: i64,
        /// The exclusive upper bound.
        high: i64,
    },
    /// `choice` was given nothing to choose from.
    #[error("choice: 'a' cannot be empty; give at least one item")]
    EmptyPopulation,
    /// `choice` probabilities that numpy would reject.
    #[error("choice: {0}")]
    BadProbabilities(String),
    /// `set_state` got a state no generator can be in.
    #[error("set_state: position {0} is out of range 0..=624")]
    BadPosition(usize),
}

/// The full generator state, as numpy's `get_state()` returns it:
/// `('MT19937', key, pos, has_gauss, cached_gaussian)`.
#[derive(Clone, Debug, PartialEq)]
pub struct State {
    /// The 624 key words.
    pub key: Box<[u32; STATE_LEN]>,
    /// The read position in `key`, 0..=624 (624: regenerate before the next draw).
    pub pos: usize,
    /// The cached second Gaussian of the polar method, if one is waiting.
    pub cached_gaussian: Option<f64>,
}

/// numpy's legacy `RandomState`: an MT19937 stream plus the cached Gaussian.
///
/// Cloning copies the whole state, so a clone continues the same stream independently.
#[derive(Clone, Debug, PartialEq)]
pub struct RandomState {
    mt: Mt19937,
    /// The second value of the last polar Box–Muller pair (`has_gauss`/`gauss` in numpy).
    gauss: Option<f64>,
}

impl RandomState {
    /// `np.random.RandomState(seed)` for an integer seed: `init_genrand(seed)`, no cached
    /// Gaussian. Every u32 is a valid seed.
    pub fn new(seed: u32) -> Self {
        RandomState {
            mt: Mt19937::new(seed),
            gauss: None,
        }
    }

    /// `np.random.RandomState(seed)` for any integer, rejecting what numpy rejects:
    /// negative seeds and seeds above `2^32 - 1` are errors, not wrapped.
    pub fn from_seed(seed: impl Into<i128>) -> Result<Self, RngError> {
        let seed = seed.into();
        u32::try_from(seed)
            .map(Self::new)
            .map_err(|_| RngError::SeedOutOfRange(seed))
    }

    /// `get_state()`: the key, the position and the cached Gaussian.
    pub fn state(&self) -> State {
        State {
            key: self.mt.key.clone(),
            pos: self.mt.pos,
            cached_gaussian: self.gauss,
        }
    }

    /// `set_state(state)`: continue from a state taken with [`RandomState::state`] (or from
    /// numpy's `get_state()`).
    pub fn set_state(&mut self, state: &State) -> Result<(), RngError> {
        if state.pos > STATE_LEN {
            return Err(RngError::BadPosition(state.pos));
        }
        self.mt.key.copy_from_slice(&state.key[..]);
        self.mt.pos = state.pos;
        self.gauss = state.cached_gaussian;
        Ok(())
    }

    /// One raw tempered 32-bit word (numpy's `random_raw` on the `MT19937` bit generator).
    pub fn next_u32(&mut self) -> u32 {
        self.mt.next_u32()
    }
}
