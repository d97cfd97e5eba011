//! Dense layer for one observation: `y = act(W·x + b)`, a matrix-vector product.
//!
//! With a batch of one every weight is used once per call, so the layer is bound by how fast
//! the weights stream from cache/memory, not by arithmetic. The weights are stored one
//! output row after another (`[N][K_pad]`, rows padded with zeros), read strictly
//! sequentially, four rows at a time so each input vector load feeds four multiply-adds.
//! The input's logical order can differ from its memory order (a flattened channels-last
//! convolution output): rows are permuted at packing time, never the input at run time.
//!
//! Weights are f32, or (opt-in, [`PackedDense::round_weights_to_bf16`]) bfloat16: half the
//! bytes to stream, widened to f32 in registers (a bf16 is the top half of an f32), so the
//! arithmetic and the input stay f32 and only the weights are rounded (to 8 significant
//! bits). No bf16 instructions are needed: any AVX-512 or AVX2 CPU runs it.

use std::ops::Range;

use super::{Activation, Isa};

/// How a dense layer's weights are stored.
#[derive(Debug, Clone)]
pub enum DenseWeights {
    /// `[n][k_pad]` f32, `k_pad` = `k` rounded up to 16.
    F32(Vec<f32>),
    /// `[n][k_pad]` bfloat16 bit patterns, `k_pad` = `k` rounded up to 32, each block of 32
    /// inputs interleaved so one 32-bit lane `i` holds inputs `i` (low half) and `16 + i`
    /// (high half): a shift and a mask widen a vector of lanes to the two f32 vectors of
    /// inputs `0..16` and `16..32`, with no shuffle.
    Bf16(Vec<u16>),
}

/// A dense layer ready to run.
#[derive(Debug, Clone)]
pub struct PackedDense {
    /// Outputs.
    pub n: usize,
    /// Inputs as stored in memory (the input buffer's length).
    pub k: usize,
    /// The row stride of the weights, in elements (see [`DenseWeights`]).
    pub k_pad: usize,
    /// The weights, zero past `k` and at input positions that hold no logical element.
    pub weights: DenseWeights,
    /// `n` biases.
    pub bias: Vec<f32>,
    /// Applied to the output.
    pub act: Activation,
}

/// The bfloat16 nearest to `x` (ties to even; NaN stays NaN).
fn bf16_bits(x: f32) -> u16 {
    half::bf16::from_f32(x).to_bits()
}

/// The f32 a bfloat16 bit pattern stands for.
fn bf16_value(bits: u16) -> f32 {
    f32::from_bits((bits as u32) << 16)
}

impl PackedDense {
    /// Packs a weight given by `w(logical_k, n)`, with `phys_of_logical[k]` the memory
    /// position of logical input `k` (identity for a plain vector) and `k_phys` the length
    /// of the input in memory.
    pub fn new(
        n: usize,
        k_phys: usize,
        phys_of_logical: &[usize],
        w: impl Fn(usize, usize) -> f32,
        bias: Option<Vec<f32>>,
    ) -> Self {
        let k_pad = k_phys.div_ceil(16) * 16;
        let mut weights = vec![0.0; n * k_pad];
        for (kl, &kp) in phys_of_logical.iter().enumerate() {
            for j in 0..n {
                weights[j * k_pad + kp] = w(kl, j);
            }
        }
        PackedDense {
            n,
            k: k_phys,
            k_pad,
            weights: DenseWeights::F32(weights),
            bias: bias.unwrap_or_else(|| vec![0.0; n]),
            act: Activation::None,
        }
    }

    /// The f32 weights and their row stride (`None` once converted to bf16), for folding a
    /// following per-channel scale into them at compile time.
    pub fn f32_rows_mut(&mut self) -> Option<(&mut [f32], usize)> {
        match &mut self.weights {
            DenseWeights::F32(w) => Some((w, self.k_pad)),
            DenseWeights::Bf16(_) => None,
        }
    }

    /// Whether the weights are stored as bfloat16.
    pub fn is_bf16(&self) -> bool {
        matches!(self.weights, DenseWeights::Bf16(_))
    }

    /// Rounds the weights to bfloat16 (nearest, ties to even), halving the bytes each call
    /// streams. The bias and the arithmetic stay f32. Does nothing if already bf16.
    pub fn round_weights_to_bf16(&mut self) {
        let DenseWeights::F32(w) = &self.weights else {
            return;
        };
        let k_pad = self.k.div_ceil(32) * 32;
        let mut packed = vec![0u16; self.n * k_pad];
        for j in 0..self.n {
            let row = &w[j * self.k_pad..][..self.k];
            let out = &mut packed[j * k_pad..][..k_pad];
            for (i, &x) in row.iter().enumerate() {
                out[bf16_slot(i)] = bf16_bits(x);
            }
        }
        self.k_pad = k_pad;
        self.weights = DenseWeights::Bf16(packed);
    }

    /// Runs the layer: `x` has `k` floats, `out` at least `n`, with the process's kernel
    /// path ([`super::isa`]).
    pub fn run(&self, x: &[f32], out: &mut [f32]) {
        self.run_on(super::isa(), x, out);
    }

    /// Runs on a given path (which must be available: checked, falling back to portable).
    pub fn run_on(&self, isa: Isa, x: &[f32], out: &mut [f32]) {
        self.run_rows(isa, x, out, 0..self.n);
    }

    /// Computes outputs `rows` only, into `out`, which holds just those (`rows.len()`
    /// floats): what one thread of a team computes. Ranges that start at a multiple of 4 give
    /// the very bits of [`PackedDense::run_on`] (rows are summed four at a time, a tail row
    /// alone, in another order).
    pub fn run_rows(&self, isa: Isa, x: &[f32], out: &mut [f32], rows: Range<usize>) {
        assert!(
            x.len() >= self.k && rows.end <= self.n && out.len() >= rows.len(),
            "dense buffers too short"
        );
        let len = rows.len();
        #[cfg(target_arch = "x86_64")]
        match (isa, &self.weights) {
            (Isa::Avx512, DenseWeights::F32(w)) if isa.available() => {
                // SAFETY: AVX-512F is present; reads stay within `k` floats of `x` (masked
                // tail) and `n·k_pad` of the weights, writes within `rows.len()` floats of
                // `out`.
                unsafe { avx512::run(self, w, x, out, rows) };
                self.act.apply(&mut out[..len]);
                return;
            }
            (Isa::Avx512, DenseWeights::Bf16(w)) if isa.available() => {
                // SAFETY: AVX-512F is present; reads stay within `k` floats of `x` (masked
                // tails) and `n·k_pad` of the weights, writes within `rows.len()` floats.
                unsafe { avx512_bf16::run(self, w, x, out, rows) };
                self.act.apply(&mut out[..len]);
                return;
            }
            (Isa::Avx2, DenseWeights::F32(w)) if isa.available() => {
                // SAFETY: AVX2 and FMA are present; reads and writes bounded as for AVX-512
                // (the tail of `x` through a masked load).
                unsafe { avx2::run(self, w, x, out, rows) };
                self.act.apply(&mut out[..len]);
                return;
            }
            (Isa::Avx2, DenseWeights::Bf16(w)) if isa.available() => {
                // SAFETY: AVX2 and FMA are present; reads and writes bounded as for AVX-512
                // (the tails of `x` through masked loads).
                unsafe { avx2_bf16::run(self, w, x, out, rows) };
                self.act.apply(&mut out[..len]);
                return;
            }
            _ => {}
        }
        let _ = isa;
        self.portable_rows(x, out, rows);
    }

    /// The portable path (and the reference the AVX-512 path is tested against).
    pub fn run_portable(&self, x: &[f32], out: &mut [f32]) {
        self.portable_rows(x, out, 0..self.n);
    }

    /// Weight `i` of row `j`, as f32.
    fn weight(&self, j: usize, i: usize) -> f32 {
        match &self.weights {
            DenseWeights::F32(w) => w[j * self.k_pad + i],
            DenseWeights::Bf16(w) => bf16_value(w[j * self.k_pad + bf16_slot(i)]),
        }
    }

    fn portable_rows(&self, x: &[f32], out: &mut [f32], rows: Range<usize>) {
        let x = &x[..self.k];
        let len = rows.len();
        for (o, j) in out[..len].iter_mut().zip(rows) {
            *o = match &self.weights {
                DenseWeights::F32(w) => dot8(&w[j * self.k_pad..][..self.k], x),
                DenseWeights::Bf16(_) => {
                    let mut lanes = [0.0f32; 8];
                    for (i, &v) in x.iter().enumerate() {
                        lanes[i % 8] += self.weight(j, i) * v;
                    }
                    lanes.iter().sum()
                }
            } + self.bias[j];
        }
        self.act.apply(&mut out[..len]);
    }
}

/// Where input `i` of a row sits in the bf16 layout (see [`DenseWeights::Bf16`]).
fn bf16_slot(i: usize) -> usize {
    let (block, at) = (i / 32, i % 32);
    32 * block + if at < 16 { 2 * at } else { 2 * (at - 16) + 1 }
}

/// `row · x` with eight independent partial sums: vectorisable without reassociating a
/// single sum, which the compiler may not do for floats.
fn dot8(row: &[f32], x: &[f32]) -> f32 {
    let mut lanes = [0.0f32; 8];
    let mut rc = row.chunks_exact(8);
    let mut xc = x.chunks_exact(8);
    for (r, v) in (&mut rc).zip(&mut xc) {
        for l in 0..8 {
            lanes[l] += r[l] * v[l];
        }
    }
    let mut s: f32 = lanes.iter().sum();
    for (r, v) in rc.remainder().iter().zip(xc.remainder()) {
        s += r * v;
    }
    s
}

#[cfg(target_arch = "x86_64")]
mod avx512 {
    use super::PackedDense;
    use std::arch::x86_64::*;
    use std::ops::Range;

    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn run(
        d: &PackedDense,
        weights: &[f32],
        x: &[f32],
        out: &mut [f32],
        rows: Range<usize>,
    ) {
        let full = d.k / 16;
        let tail = d.k % 16;
        let mask: __mmask16 = ((1u32 << tail) - 1) as __mmask16;
        let xp = x.as_ptr();
        // `out` holds rows `rows` only: row `j` is `out[j - first]`.
        let first = rows.start;
        let mut j = first;
        while j + 4 <= rows.end {
            let w = weights.as_ptr().add(j * d.k_pad);
            let (w0, w1, w2, w3) = (w, w.add(d.k_pad), w.add(2 * d.k_pad), w.add(3 * d.k_pad));
            let mut a = [_mm512_setzero_ps(); 8];
            let mut i = 0;
            // Two accumulators per row hide the multiply-add latency.
            while i + 2 <= full {
                let o = 16 * i;
                let x0 = _mm512_loadu_ps(xp.add(o));
                let x1 = _mm512_loadu_ps(xp.add(o + 16));
                a[0] = _mm512_fmadd_ps(_mm512_loadu_ps(w0.add(o)), x0, a[0]);
                a[1] = _mm512_fmadd_ps(_mm512_loadu_ps(w1.add(o)), x0, a[1]);
                a[2] = _mm512_fmadd_ps(_mm512_loadu_ps(w2.add(o)), x0, a[2]);
                a[3] = _mm512_fmadd_ps(_mm512_loadu_ps(w3.add(o)), x0, a[3]);
                a[4] = _mm512_fmadd_ps(_mm512_loadu_ps(w0.add(o + 16)), x1, a[4]);
                a[5] = _mm512_fmadd_ps(_mm512_loadu_ps(w1.add(o + 16)), x1, a[5]);
                a[6] = _mm512_fmadd_ps(_mm512_loadu_ps(w2.add(o + 16)), x1, a[6]);
                a[7] = _mm512_fmadd_ps(_mm512_loadu_ps(w3.add(o + 16)), x1, a[7]);
                i += 2;
            }
            if i < full {
                let o = 16 * i;
                let x0 = _mm512_loadu_ps(xp.add(o));
                a[0] = _mm512_fmadd_ps(_mm512_loadu_ps(w0.add(o)), x0, a[0]);
                a[1] = _mm512_fmadd_ps(_mm512_loadu_ps(w1.add(o)), x0, a[1]);
                a[2] = _mm512_fmadd_ps(_mm512_loadu_ps(w2.add(o)), x0, a[2]);
                a[3] = _mm512_fmadd_ps(_mm512_loadu_ps(w3.add(o)), x0, a[3]);
            }
            if tail > 0 {
                let o = 16 * full;
                let x0 = _mm512_maskz_loadu_ps(mask, xp.add(o));
                a[0] = _mm512_fmadd_ps(_mm512_loadu_ps(w0.add(o)), x0, a[0]);
                a[1] = _mm512_fmadd_ps(_mm512_loadu_ps(w1.add(o)), x0, a[1]);
                a[2] = _mm512_fmadd_ps(_mm512_loadu_ps(w2.add(o)), x0, a[2]);
                a[3] = _mm512_fmadd_ps(_mm512_loadu_ps(w3.add(o)), x0, a[3]);
            }
            for r in 0..4 {
                let s = _mm512_reduce_add_ps(_mm512_add_ps(a[r], a[r + 4]));
                *out.get_unchecked_mut(j - first + r) = s + d.bias[j + r];
            }
            j += 4;
        }
        while j < rows.end {
            let w = weights.as_ptr().add(j * d.k_pad);
            let mut a = _mm512_setzero_ps();
            for i in 0..full {
                a = _mm512_fmadd_ps(
                    _mm512_loadu_ps(w.add(16 * i)),
                    _mm512_loadu_ps(xp.add(16 * i)),
                    a,
                );
            }
            if tail > 0 {
                let x0 = _mm512_maskz_loadu_ps(mask, xp.add(16 * full));
                a = _mm512_fmadd_ps(_mm512_loadu_ps(w.add(16 * full)), x0, a);
            }
            *out.get_unchecked_mut(j - first) = _mm512_reduce_add_ps(a) + d.bias[j];
            j += 1;
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    //! The AVX-512 kernel's scheme with 8-float vectors: four rows at a time, two
    //! accumulators per row (8 registers), the shared input vectors loaded once.
    use super::PackedDense;
    use std::arch::x86_64::*;
    use std::ops::Range;

    /// The sum of a vector's eight lanes.
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn sum(v: __m256) -> f32 {
        let s = _mm_add_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps::<1>(v));
        let s = _mm_add_ps(s, _mm_movehl_ps(s, s));
        _mm_cvtss_f32(_mm_add_ss(s, _mm_shuffle_ps::<1>(s, s)))
    }

    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn run(
        d: &PackedDense,
        weights: &[f32],
        x: &[f32],
        out: &mut [f32],
        rows: Range<usize>,
    ) {
        let full = d.k / 8;
        let tail = d.k % 8;
        // Lanes below `tail` load, the rest read as zero (and touch no memory).
        let lanes: [i32; 8] = std::array::from_fn(|i| if i < tail { -1 } else { 0 });
        let mask = _mm256_loadu_si256(lanes.as_ptr().cast());
        let xp = x.as_ptr();
        // `out` holds rows `rows` only: row `j` is `out[j - first]`.
        let first = rows.start;
        let mut j = first;
        while j + 4 <= rows.end {
            let w = weights.as_ptr().add(j * d.k_pad);
            let rows = [w, w.add(d.k_pad), w.add(2 * d.k_pad), w.add(3 * d.k_pad)];
            let mut a = [_mm256_setzero_ps(); 8];
            let mut i = 0;
            while i + 2 <= full {
                let (x0, x1) = (
                    _mm256_loadu_ps(xp.add(8 * i)),
                    _mm256_loadu_ps(xp.add(8 * i + 8)),
                );
                for (r, row) in rows.iter().enumerate() {
                    a[r] = _mm256_fmadd_ps(_mm256_loadu_ps(row.add(8 * i)), x0, a[r]);
                    a[r + 4] = _mm256_fmadd_ps(_mm256_loadu_ps(row.add(8 * i + 8)), x1, a[r + 4]);
                }
                i += 2;
            }
            if i < full {
                let x0 = _mm256_loadu_ps(xp.add(8 * i));
                for (r, row) in rows.iter().enumerate() {
                    a[r] = _mm256_fmadd_ps(_mm256_loadu_ps(row.add(8 * i)), x0, a[r]);
                }
            }
            if tail > 0 {
                let x0 = _mm256_maskload_ps(xp.add(8 * full), mask);
                for (r, row) in rows.iter().enumerate() {
                    a[r] = _mm256_fmadd_ps(_mm256_loadu_ps(row.add(8 * full)), x0, a[r]);
                }
            }
            for r in 0..4 {
                *out.get_unchecked_mut(j - first + r) =
                    sum(_mm256_add_ps(a[r], a[r + 4])) + d.bias[j + r];
            }
            j += 4;
        }
        while j < rows.end {
            let w = weights.as_ptr().add(j * d.k_pad);
            let mut a = _mm256_setzero_ps();
            for i in 0..full {
                a = _mm256_fmadd_ps(
                    _mm256_loadu_ps(w.add(8 * i)),
                    _mm256_loadu_ps(xp.add(8 * i)),
                    a,
                );
            }
            if tail > 0 {
                let x0 = _mm256_maskload_ps(xp.add(8 * full), mask);
                a = _mm256_fmadd_ps(_mm256_loadu_ps(w.add(8 * full)), x0, a);
            }
            *out.get_unchecked_mut(j - first) = sum(a) + d.bias[j];
            j += 1;
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod avx512_bf16 {
    //! The f32 kernel's scheme on bf16 weights: four rows at a time, two accumulators per
    //! row; per block of 32 inputs one 64-byte load per row, widened to f32 by a shift
    //! (inputs 0..16, the low halves) and a mask (inputs 16..32, the high halves).
    use super::PackedDense;
    use std::arch::x86_64::*;
    use std::ops::Range;

    /// Inputs `32b..32b+16` and `32b+16..32b+32` of `x` (`k` long), zero past `k`.
    #[inline]
    #[target_feature(enable = "avx512f")]
    unsafe fn inputs(xp: *const f32, k: usize, b: usize) -> (__m512, __m512) {
        let o = 32 * b;
        let rem = k - o;
        if rem >= 32 {
            return (_mm512_loadu_ps(xp.add(o)), _mm512_loadu_ps(xp.add(o + 16)));
        }
        let mask = |n: usize| ((1u32 << n.min(16)) - 1) as __mmask16;
        let lo = _mm512_maskz_loadu_ps(mask(rem), xp.add(o));
        let hi = if rem > 16 {
            _mm512_maskz_loadu_ps(mask(rem - 16), xp.add(o + 16))
        } else {
            _mm512_setzero_ps()
        };
        (lo, hi)
    }

    /// Adds row block `b` (at `w`) times the inputs to the accumulators `lo`, `hi`.
    #[inline]
    #[target_feature(enable = "avx512f")]
    unsafe fn fma_block(w: *const u16, x: (__m512, __m512), lo: &mut __m512, hi: &mut __m512) {
        let v = _mm512_loadu_si512(w.cast());
        let high_halves = _mm512_set1_epi32(0xFFFF_0000u32 as i32);
        let w_lo = _mm512_castsi512_ps(_mm512_slli_epi32::<16>(v));
        let w_hi = _mm512_castsi512_ps(_mm512_and_si512(v, high_halves));
        *lo = _mm512_fmadd_ps(w_lo, x.0, *lo);
        *hi = _mm512_fmadd_ps(w_hi, x.1, *hi);
    }

    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn run(
        d: &PackedDense,
        weights: &[u16],
        x: &[f32],
        out: &mut [f32],
        rows: Range<usize>,
    ) {
        let blocks = d.k_pad / 32;
        let xp = x.as_ptr();
        let first = rows.start;
        let mut j = first;
        while j + 4 <= rows.end {
            let w = weights.as_ptr().add(j * d.k_pad);
            let r = [w, w.add(d.k_pad), w.add(2 * d.k_pad), w.add(3 * d.k_pad)];
            let mut a = [_mm512_setzero_ps(); 8];
            for b in 0..blocks {
                let xv = inputs(xp, d.k, b);
                let [a0, a1, a2, a3, a4, a5, a6, a7] = &mut a;
                fma_block(r[0].add(32 * b), xv, a0, a4);
                fma_block(r[1].add(32 * b), xv, a1, a5);
                fma_block(r[2].add(32 * b), xv, a2, a6);
                fma_block(r[3].add(32 * b), xv, a3, a7);
            }
            for i in 0..4 {
                let s = _mm512_reduce_add_ps(_mm512_add_ps(a[i], a[i + 4]));
                *out.get_unchecked_mut(j - first + i) = s + d.bias[j + i];
            }
            j += 4;
        }
        while j < rows.end {
            let w = weights.as_ptr().add(j * d.k_pad);
            let (mut lo, mut hi) = (_mm512_setzero_ps(), _mm512_setzero_ps());
            for b in 0..blocks {
                fma_block(w.add(32 * b), inputs(xp, d.k, b), &mut lo, &mut hi);
            }
            *out.get_unchecked_mut(j - first) =
                _mm512_reduce_add_ps(_mm512_add_ps(lo, hi)) + d.bias[j];
            j += 1;
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod avx2_bf16 {
    //! The `avx512_bf16` kernel's scheme on AVX2 (8-float vectors; no bf16 instructions):
    //! per block of 32 inputs two 32-byte
    //! loads per row; the first widens to inputs 0..8 (shift) and 16..24 (mask), the second
    //! to 8..16 and 24..32. Four rows, two accumulators each.
    use super::PackedDense;
    use std::arch::x86_64::*;
    use std::ops::Range;

    /// The sum of a vector's eight lanes.
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn sum(v: __m256) -> f32 {
        let s = _mm_add_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps::<1>(v));
        let s = _mm_add_ps(s, _mm_movehl_ps(s, s));
        _mm_cvtss_f32(_mm_add_ss(s, _mm_shuffle_ps::<1>(s, s)))
    }

    /// Inputs `32b + 8q .. 32b + 8q + 8` for q = 0..4, zero past `k`.
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn inputs(xp: *const f32, k: usize, b: usize) -> [__m256; 4] {
        let o = 32 * b;
        let rem = k - o;
        if rem >= 32 {
            return std::array::from_fn(|q| _mm256_loadu_ps(xp.add(o + 8 * q)));
        }
        std::array::from_fn(|q| {
            let n = rem.saturating_sub(8 * q).min(8);
            if n == 0 {
                return _mm256_setzero_ps();
            }
            let lanes: [i32; 8] = std::array::from_fn(|i| if i < n { -1 } else { 0 });
            _mm256_maskload_ps(xp.add(o + 8 * q), _mm256_loadu_si256(lanes.as_ptr().cast()))
        })
    }

    /// Adds row block `b` (at `w`) times the inputs to the accumulators `lo`, `hi`.
    #[inline]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn fma_block(w: *const u16, x: &[__m256; 4], lo: &mut __m256, hi: &mut __m256) {
        let high_halves = _mm256_set1_epi32(0xFFFF_0000u32 as i32);
        for half in 0..2 {
            let v = _mm256_loadu_si256(w.add(16 * half).cast());
            let w_lo = _mm256_castsi256_ps(_mm256_slli_epi32::<16>(v));
            let w_hi = _mm256_castsi256_ps(_mm256_and_si256(v, high_halves));
            *lo = _mm256_fmadd_ps(w_lo, x[half], *lo);
            *hi = _mm256_fmadd_ps(w_hi, x[2 + half], *hi);
        }
    }

    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn run(
        d: &PackedDense,
        weights: &[u16],
        x: &[f32],
        out: &mut [f32],
        rows: Range<usize>,
    ) {
        let blocks = d.k_pad / 32;
        let xp = x.as_ptr();
        let first = rows.start;
        let mut j = first;
        while j + 4 <= rows.end {
            let w = weights.as_ptr().add(j * d.k_pad);
            let r = [w, w.add(d.k_pad), w.add(2 * d.k_pad), w.add(3 * d.k_pad)];
            let mut a = [_mm256_setzero_ps(); 8];
            for b in 0..blocks {
                let xv = inputs(xp, d.k, b);
                let [a0, a1, a2, a3, a4, a5, a6, a7] = &mut a;
                fma_block(r[0].add(32 * b), &xv, a0, a4);
                fma_block(r[1].add(32 * b), &xv, a1, a5);
                fma_block(r[2].add(32 * b), &xv, a2, a6);
                fma_block(r[3].add(32 * b), &xv, a3, a7);
            }
            for i in 0..4 {
                *out.get_unchecked_mut(j - first + i) =
                    sum(_mm256_add_ps(a[i], a[i + 4])) + d.bias[j + i];
            }
            j += 4;
        }
        while j < rows.end {
            let w = weights.as_ptr().add(j * d.k_pad);
            let (mut lo, mut hi) = (_mm256_setzero_ps(), _mm256_setzero_ps());
            for b in 0..blocks {
                fma_block(w.add(32 * b), &inputs(xp, d.k, b), &mut lo, &mut hi);
            }
            *out.get_unchecked_mut(j - first) = sum(_mm256_add_ps(lo, hi)) + d.bias[j];
            j += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rand_vec(n: usize, seed: u64) -> Vec<f32> {
        crate::engine::test_values::uniform(n, seed, -0.5, 0.5)
    }

    fn check(n: usize, k: usize) {
        let w = rand_vec(n * k, 7); // [k][n], like an ONNX MatMul right operand
        let x = rand_vec(k, 8);
        let b = rand_vec(n, 9);
        let ident: Vec<usize> = (0..k).collect();
        let f32_layer = PackedDense::new(n, k, &ident, |kl, j| w[kl * n + j], Some(b.clone()));
        let mut bf16_layer = f32_layer.clone();
        bf16_layer.round_weights_to_bf16();
        // The bf16 layer computes with the weights rounded to bf16, exactly as given here.
        let round = |v: f32| bf16_value(bf16_bits(v));
        for (d, weight) in [
            (&f32_layer, &(|v: f32| v) as &dyn Fn(f32) -> f32),
            (&bf16_layer, &round),
        ] {
            for isa in Isa::all_available() {
                let mut got = vec![f32::NAN; n];
                d.run_on(isa, &x, &mut got);
                for (j, &got) in got.iter().enumerate() {
                    let want: f64 = (0..k)
                        .map(|i| (x[i] * weight(w[i * n + j])) as f64)
                        .sum::<f64>()
                        + b[j] as f64;
                    assert!(
                        (got as f64 - want).abs() < 1e-4,
                        "{isa:?} bf16 {} n {n} k {k} j {j}: {got} vs {want}",
                        d.is_bf16()
                    );
                }
            }
        }
    }

    #[test]
    fn bf16_rounds_to_nearest_even_and_widens_exactly() {
        assert_eq!(bf16_bits(1.0), 0x3F80);
        assert_eq!(bf16_value(0x3F80), 1.0);
        // 1 + 2^-8 is halfway between 1 and 1 + 2^-7: ties go to the even pattern (1.0).
        assert_eq!(bf16_bits(1.0 + 1.0 / 256.0), 0x3F80);
        // Just above halfway rounds up.
        assert_eq!(bf16_bits(f32::from_bits(0x3F80_8001)), 0x3F81);
        assert!(bf16_value(bf16_bits(f32::NAN)).is_nan());
        assert_eq!(bf16_value(bf16_bits(-0.0)).to_bits(), (-0.0f32).to_bits());
        // Half a unit in the last of 8 significant bits: at most 2^-8 relative.
        for &v in &rand_vec(1000, 3) {
            let r = bf16_value(bf16_bits(v));
            assert!((r - v).abs() <= v.abs() / 256.0, "{v} -> {r}");
        }
    }

    #[test]
    fn the_bf16_layout_interleaves_each_block_of_32() {
        assert_eq!(bf16_slot(0), 0);
        assert_eq!(bf16_slot(16), 1);
        assert_eq!(bf16_slot(1), 2);
        assert_eq!(bf16_slot(31), 31);
        assert_eq!(bf16_slot(32), 32);
        assert_eq!(bf16_slot(48), 33);
        let mut seen: Vec<usize> = (0..64).map(bf16_slot).collect();
        seen.sort();
        assert_eq!(seen, (0..64).collect::<Vec<_>>());
    }

    #[test]
    fn matches_reference_on_many_shapes() {
        for (n, k) in [
            (50, 39200),
            (1024, 50),
            (6, 1024),
            (1, 1),
            (5, 17),
            (9, 33),
            (4, 31),
        ] {
            check(n, k);
        }
    }

    #[test]
    fn row_ranges_put_together_equal_the_whole_output() {
        let (n, k) = (50, 1000);
        let w = rand_vec(n * k, 10);
        let ident: Vec<usize> = (0..k).collect();
        let mut d = PackedDense::new(n, k, &ident, |kl, j| w[kl * n + j], Some(rand_vec(n, 11)));
        d.act = Activation::Other(crate::engine::kernels::elementwise::Unary::Tanh);
        let x = rand_vec(k, 12);
        let mut bf16 = d.clone();
        bf16.round_weights_to_bf16();
        for d in [&d, &bf16] {
            for isa in Isa::all_available() {
                let mut whole = vec![f32::NAN; n];
                d.run_on(isa, &x, &mut whole);
                let mut parts = vec![f32::NAN; n];
                // Ranges starting at multiples of four (one of four rows, one ending in the
                // tail).
                for rows in [0..4, 4..20, 20..n] {
                    d.run_rows(isa, &x, &mut parts[rows.clone()], rows);
                }
                assert_eq!(whole, parts, "{isa:?} bf16 {}", d.is_bf16());
            }
        }
    }

    #[test]
    fn permuted_inputs_are_read_in_logical_order() {
        // Logical input k lives at memory position perm[k]; position 2 holds no element.
        let perm = [3usize, 0, 1];
        let x_mem = [20.0f32, 30.0, 0.0, 10.0]; // logical x = [10, 20, 30]
        let w = [1.0f32, 2.0, 3.0]; // one output
        let d = PackedDense::new(1, 4, &perm, |k, _| w[k], None);
        let mut bf16 = d.clone();
        bf16.round_weights_to_bf16(); // 1, 2, 3 are exact in bf16
        for d in [&d, &bf16] {
            for isa in Isa::all_available() {
                let mut out = [0.0];
                d.run_on(isa, &x_mem, &mut out);
                assert_eq!(out[0], 10.0 + 40.0 + 90.0, "{isa:?}");
            }
        }
    }
}
