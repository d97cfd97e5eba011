//! The AVX512-BF16 weight-gradient kernel over pairs of channels-last bf16 images.
//!
//! `vdpbf16ps` multiplies pairs of bf16 values and adds both products to one f32 lane, so the
//! sum it takes must run over pairs: here the pairs are two images of the batch at the same
//! pixel (no odd widths or borders to pad). Both images' inputs and output gradients are first
//! interleaved (`[pixel][channel] → (image n, image n+1)` as one 32-bit word); the kernel then
//! loads 16 consecutive taps of the input pair (a run of one kernel row: (kx, ci) are adjacent
//! in channels-last memory) and broadcasts one output channel's gradient pair, so every
//! operand is at a fixed displacement from two pointers and no tap offset lives in a register.

use std::arch::x86_64::*;

use super::ConvShape;

/// Tap vectors (16 taps each) per register block.
pub const VECTORS: usize = 3;
/// Output channels per register block: 3 × 8 = 24 accumulators (of 32 registers).
pub const CHANNELS: usize = 8;

/// The tap vectors of one kernel window: for each, the offset (in pairs) of its first tap
/// from the window's corner, and the kernel row it lies in; padded with copies of the first
/// (whose sums are dropped) to whole register blocks. Each kernel row's `kernel × cin`
/// adjacent taps take `⌈kernel·cin / 16⌉` vectors; the lanes past the row's end read
/// whatever follows in memory and are dropped too.
pub fn tap_vectors(s: &ConvShape) -> Vec<(usize, usize)> {
    let row = s.kernel * s.cin;
    let mut vectors: Vec<(usize, usize)> = (0..s.kernel)
        .flat_map(|ky| (0..row.div_ceil(16)).map(move |j| (ky * s.in_w * s.cin + 16 * j, ky)))
        .collect();
    let first = vectors[0];
    vectors.resize(vectors.len().div_ceil(VECTORS) * VECTORS, first);
    vectors
}

/// `out[2i] = a[i]`, `out[2i + 1] = b[i]`: two images' bf16 values as one pair per word.
///
/// # Safety
/// The CPU has AVX-512F; `b` and `out` are at least as long as `a`.
#[target_feature(enable = "avx512f")]
pub unsafe fn interleave(a: &[u16], b: &[u16], out: &mut [u32]) {
    let n = a.len();
    let mut i = 0;
    while i + 16 <= n {
        let lo = _mm512_cvtepu16_epi32(_mm256_loadu_si256(a.as_ptr().add(i) as *const __m256i));
        let hi = _mm512_cvtepu16_epi32(_mm256_loadu_si256(b.as_ptr().add(i) as *const __m256i));
        let pair = _mm512_or_si512(lo, _mm512_slli_epi32::<16>(hi));
        _mm512_storeu_si512(out.as_mut_ptr().add(i) as *mut __m512i, pair);
        i += 16;
    }
    for j in i..n {
        out[j] = u32::from(a[j]) | (u32::from(b[j]) << 16);
    }
}

/// `dw[v][co][lane] += Σ_{pair, oy, ox} x[oy·s + ky][ox·s + ...][...] · dy[oy][ox][co]` for each
/// tap vector `v` of `vectors` (its 16 lanes the 16 taps from its offset on), and
/// `db[co] += Σ dy[oy][ox][co]`, over one interleaved image pair.
///
/// # Safety
/// The CPU has AVX-512F and AVX512-BF16; `x` holds one interleaved input image of `s` plus at
/// least 16 words after it, `dy` one interleaved output image; `vectors` comes from
/// [`tap_vectors`] for `s`; `dw` is `vectors.len() × cout × 16` and `db` `cout` long; `cout` is
/// a multiple of [`CHANNELS`] and of 16.
#[target_feature(enable = "avx512f,avx512bf16")]
pub unsafe fn weight_grad(
    s: &ConvShape,
    x: &[u32],
    dy: &[u32],
    vectors: &[(usize, usize)],
    dw: &mut [f32],
    db: &mut [f32],
) {
    let pix_stride = s.stride * s.cin;
    for oy in 0..s.out_h {
        let x_row = x.as_ptr().add(oy * s.stride * s.in_w * s.cin);
        let dy_row = dy.as_ptr().add(oy * s.out_w * s.cout);
        for (b, block) in vectors.chunks_exact(VECTORS).enumerate() {
            let offsets: [usize; VECTORS] = std::array::from_fn(|v| block[v].0);
            for c0 in (0..s.cout).step_by(CHANNELS) {
                // dw rows (v, co) of this block, 16 lanes each.
                let at = |v: usize, c: usize| ((b * VECTORS + v) * s.cout + c0 + c) * 16;
                let mut acc = [[_mm512_setzero_ps(); VECTORS]; CHANNELS];
                for (c, acc_c) in acc.iter_mut().enumerate() {
                    for (v, acc_cv) in acc_c.iter_mut().enumerate() {
                        *acc_cv = _mm512_loadu_ps(dw.as_ptr().add(at(v, c)));
                    }
                }
                let mut xp = x_row;
                let mut dp = dy_row.add(c0);
                for _ in 0..s.out_w {
                    let xv: [__m512bh; VECTORS] = std::array::from_fn(|v| {
                        bh(_mm512_loadu_si512(xp.add(offsets[v]) as *const __m512i))
                    });
                    for (c, acc_c) in acc.iter_mut().enumerate() {
                        let d = bh(_mm512_set1_epi32(*dp.add(c) as i32));
                        for (acc_cv, &xv) in acc_c.iter_mut().zip(&xv) {
                            *acc_cv = _mm512_dpbf16_ps(*acc_cv, xv, d);
                        }
                    }
                    xp = xp.add(pix_stride);
                    dp = dp.add(s.cout);
                }
                for (c, acc_c) in acc.iter().enumerate() {
                    for (v, &acc_cv) in acc_c.iter().enumerate() {
                        _mm512_storeu_ps(dw.as_mut_ptr().add(at(v, c)), acc_cv);
                    }
                }
            }
        }
        // The bias: each pair's two gradients times bf16 1.0 (exact), summed in f32.
        let ones = bh(_mm512_set1_epi32(0x3f80_3f80));
        for c0 in (0..s.cout).step_by(16) {
            let mut acc = _mm512_loadu_ps(db.as_ptr().add(c0));
            for ox in 0..s.out_w {
                let d = bh(_mm512_loadu_si512(
                    dy_row.add(ox * s.cout + c0) as *const __m512i
                ));
                acc = _mm512_dpbf16_ps(acc, d, ones);
            }
            _mm512_storeu_ps(db.as_mut_ptr().add(c0), acc);
        }
    }
}

/// The same 512 bits as 32 bf16 values.
#[inline]
#[target_feature(enable = "avx512f")]
fn bh(v: __m512i) -> __m512bh {
    // SAFETY: both are 512-bit vectors with no invalid bit patterns.
    unsafe { std::mem::transmute::<__m512i, __m512bh>(v) }
}
