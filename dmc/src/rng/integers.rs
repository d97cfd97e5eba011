//! `randint` as the legacy `RandomState` computes it for the default int64 dtype: the masked
//! rejection method (numpy keeps it, not Lemire's, for backward compatibility), drawing one
//! word per try when the range fits in 32 bits and two otherwise.

use super::{RandomState, RngError};

impl RandomState {
    /// `randint(low, high)`: an integer in `[low, high)`.
    pub fn randint(&mut self, low: i64, high: i64) -> Result<i64, RngError> {
        let range = closed_range(low, high)?;
        Ok(self.bounded(low, range))
    }

    /// `randint(low, high, n)`: `n` integers in `[low, high)`, in stream order.
    pub fn randint_n(&mut self, low: i64, high: i64, n: usize) -> Result<Vec<i64>, RngError> {
        let range = closed_range(low, high)?;
        Ok((0..n).map(|_| self.bounded(low, range)).collect())
    }

    /// `random_bounded_uint64_fill` for one value: `off + v` with `v` uniform in `[0, range]`.
    fn bounded(&mut self, off: i64, range: u64) -> i64 {
        let v = if range == 0 {
            0
        } else if range == u64::from(u32::MAX) {
            u64::from(self.mt.next_u32())
        } else if range < u64::from(u32::MAX) {
            // range < 2^32 - 1, so the mask fits in 32 bits as well.
            let mask = mask_for(range) as u32;
            loop {
                let v = self.mt.next_u32() & mask;
                if u64::from(v) <= range {
                    break u64::from(v);
                }
            }
        } else if range == u64::MAX {
            self.mt.next_u64()
        } else {
            let mask = mask_for(range);
            loop {
                let v = self.mt.next_u64() & mask;
                if v <= range {
                    break v;
                }
            }
        };
        // Two's-complement wrap, as numpy's `(int64_t)(off + v)` on uint64.
        off.wrapping_add_unsigned(v)
    }
}

/// The closed range `high - 1 - low` as numpy's generator takes it.
fn closed_range(low: i64, high: i64) -> Result<u64, RngError> {
    if low >= high {
        return Err(RngError::EmptyInterval { low, high });
    }
    // high - 1 - low fits in u64 for any low < high.
    Ok((i128::from(high) - 1 - i128::from(low)) as u64)
}

/// The smallest all-ones bit mask `>= max` (`gen_mask`).
fn mask_for(max: u64) -> u64 {
    let mut mask = max;
    for shift in [1, 2, 4, 8, 16, 32] {
        mask |= mask >> shift;
    }
    mask
}
