//! Dense layer for one observation: `y = act(W·x + b)`, a matrix-vector product.
//!
//! With a batch of one every weight is used once per call, so the layer is bound by how fast
//! the weights stream from cache/memory, not by arithmetic. The weights are stored one
//! output row after another (`[N][K_pad]`, rows padded to 16 floats with zeros), read
//! strictly sequentially, four rows at a time so each input vector load feeds four
//! multiply-adds. The input's logical order can differ from its memory order (a flattened
//! channels-last convolution output): rows are permuted at packing time, never the input at
//! run time.

use std::ops::Range;

use super::{Activation, Isa};

/// A dense layer ready to run.
#[derive(Debug, Clone)]
pub struct PackedDense {
    /// Outputs.
    pub n: usize,
    /// Inputs as stored in memory (the input buffer's length).
    pub k: usize,
    /// `k` rounded up to 16: the row stride of `weights`.
    pub k_pad: usize,
    /// `[n][k_pad]`, zero past `k` and at input positions that hold no logical element.
    pub weights: Vec<f32>,
    /// `n` biases.
    pub bias: Vec<f32>,
    /// Applied to the output.
    pub act: Activation,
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
            weights,
            bias: bias.unwrap_or_else(|| vec![0.0; n]),
            act: Activation::None,
        }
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
        match isa {
            Isa::Avx512 if isa.available() => {
                // SAFETY: AVX-512F is present; reads stay within `k` floats of `x` (masked
                // tail) and `n·k_pad` of the weights, writes within `rows.len()` floats of
                // `out`.
                unsafe { avx512::run(self, x, out, rows) };
                self.act.apply(&mut out[..len]);
                return;
            }
            Isa::Avx2 if isa.available() => {
                // SAFETY: AVX2 and FMA are present; reads and writes bounded as for AVX-512
                // (the tail of `x` through a masked load).
                unsafe { avx2::run(self, x, out, rows) };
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

    fn portable_rows(&self, x: &[f32], out: &mut [f32], rows: Range<usize>) {
        let x = &x[..self.k];
        let len = rows.len();
        for (o, j) in out[..len].iter_mut().zip(rows) {
            let row = &self.weights[j * self.k_pad..][..self.k];
            // Eight independent partial sums: vectorisable without reassociating a single
            // sum, which the compiler may not do for floats.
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
            *o = s + self.bias[j];
        }
        self.act.apply(&mut out[..len]);
    }
}

#[cfg(target_arch = "x86_64")]
mod avx512 {
    use super::PackedDense;
    use std::arch::x86_64::*;
    use std::ops::Range;

    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn run(d: &PackedDense, x: &[f32], out: &mut [f32], rows: Range<usize>) {
        let full = d.k / 16;
        let tail = d.k % 16;
        let mask: __mmask16 = ((1u32 << tail) - 1) as __mmask16;
        let xp = x.as_ptr();
        // `out` holds rows `rows` only: row `j` is `out[j - first]`.
        let first = rows.start;
        let mut j = first;
        while j + 4 <= rows.end {
            let w = d.weights.as_ptr().add(j * d.k_pad);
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
            let w = d.weights.as_ptr().add(j * d.k_pad);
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
    pub(super) unsafe fn run(d: &PackedDense, x: &[f32], out: &mut [f32], rows: Range<usize>) {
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
            let w = d.weights.as_ptr().add(j * d.k_pad);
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
            let w = d.weights.as_ptr().add(j * d.k_pad);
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
        let d = PackedDense::new(n, k, &ident, |kl, j| w[kl * n + j], Some(b.clone()));
        for isa in Isa::all_available() {
            let mut got = vec![f32::NAN; n];
            d.run_on(isa, &x, &mut got);
            for (j, &got) in got.iter().enumerate() {
                let want: f64 =
                    (0..k).map(|i| (x[i] * w[i * n + j]) as f64).sum::<f64>() + b[j] as f64;
                assert!(
                    (got as f64 - want).abs() < 1e-4,
                    "{isa:?} n {n} k {k} j {j}: {got} vs {want}"
                );
            }
        }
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
        for isa in Isa::all_available() {
            let mut whole = vec![f32::NAN; n];
            d.run_on(isa, &x, &mut whole);
            let mut parts = vec![f32::NAN; n];
            // Ranges starting at multiples of four (one of four rows, one ending in the tail).
            for rows in [0..4, 4..20, 20..n] {
                d.run_rows(isa, &x, &mut parts[rows.clone()], rows);
            }
            assert_eq!(whole, parts, "{isa:?}");
        }
    }

    #[test]
    fn permuted_inputs_are_read_in_logical_order() {
        // Logical input k lives at memory position perm[k]; position 2 holds no element.
        let perm = [3usize, 0, 1];
        let x_mem = [20.0f32, 30.0, 0.0, 10.0]; // logical x = [10, 20, 30]
        let w = [1.0f32, 2.0, 3.0]; // one output
        let d = PackedDense::new(1, 4, &perm, |k, _| w[k], None);
        for isa in Isa::all_available() {
            let mut out = [0.0];
            d.run_on(isa, &x_mem, &mut out);
            assert_eq!(out[0], 10.0 + 40.0 + 90.0, "{isa:?}");
        }
    }
}
