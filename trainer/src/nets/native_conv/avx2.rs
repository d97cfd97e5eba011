//! The AVX2 + FMA kernels: a forward convolution and a weight gradient, both over
//! channels-last (`[H][W][C]`) images of one batch, 3×3-or-any kernels, output channels a
//! multiple of 16.
//!
//! Both keep 12 accumulators in registers (of 16) and stream the taps or the pixels, as the
//! runtime's batch-one kernel does: per step two 8-float loads of the 16-channel side, six
//! broadcasts of the other side, twelve fused multiply-adds.

use std::arch::x86_64::*;

use super::{ConvShape, Epilogue, TAP_BLOCK};

/// Output pixels per register block of the forward kernel, largest first.
const BLOCKS: [usize; 3] = [6, 5, 4];

/// Of [`BLOCKS`], the one computing the fewest pixels for a row of `width` (the runtime's
/// rule: the last block of a row overlaps the one before).
fn block_for(width: usize) -> usize {
    runtime::conv_row_block(width, &BLOCKS)
}

/// `out[n][oy][ox][co] = then(bias[co] + Σ_tap x[n][oy·s + ky][ox·s + kx][ci] · w[tap][co])`
/// for the images of `x` (and `out`), taps in (ky, kx, ci) order. Input rows outside
/// `nonzero_rows` are known to be zero: the kernel rows over them are skipped (the input
/// gradient's zero border; `0..in_h` skips nothing).
///
/// # Safety
/// The CPU has AVX2 and FMA; `x` holds `x.len() / shape.in_len()` whole images and `out` as
/// many whole outputs (a gate as many as `out`); `w` is `[taps][cout]`, `bias` `cout` long.
#[target_feature(enable = "avx2,fma")]
pub unsafe fn forward(
    s: &ConvShape,
    x: &[f32],
    w: &[f32],
    bias: &[f32],
    then: Epilogue,
    out: &mut [f32],
    nonzero_rows: std::ops::Range<usize>,
) {
    let window = s.window_offsets();
    // Taps (and weight rows) of one kernel row.
    let row_taps = s.kernel * s.cin;
    let pix_stride = s.stride * s.cin;
    let p = block_for(s.out_w);
    let images = x
        .chunks_exact(s.in_len())
        .zip(out.chunks_exact_mut(s.out_len()));
    for (n, (img, out_img)) in images.enumerate() {
        let gate_img = match then {
            Epilogue::Gate(g) => g.as_ptr().add(n * s.out_len()),
            _ => std::ptr::null(),
        };
        for c0 in (0..s.cout).step_by(16) {
            for oy in 0..s.out_h {
                // The kernel rows ky whose input row oy·stride + ky may be nonzero.
                let top = oy * s.stride;
                let ky_end = nonzero_rows.end.saturating_sub(top).min(s.kernel);
                let ky_start = nonzero_rows.start.saturating_sub(top).min(ky_end);
                let window = &window[ky_start * s.kernel..ky_end * s.kernel];
                let w_rows = w.as_ptr().add(ky_start * row_taps * s.cout);
                let mut x0 = 0;
                while x0 < s.out_w {
                    // Overlap the last block with the previous one rather than run a narrower
                    // tail; the recomputed pixels get the same values.
                    let xs0 = if x0 + p > s.out_w { s.out_w - p } else { x0 };
                    let a = Block {
                        inp: img
                            .as_ptr()
                            .add((oy * s.stride * s.in_w + xs0 * s.stride) * s.cin),
                        pix_stride,
                        window,
                        cin: s.cin,
                        w: w_rows.add(c0),
                        cout: s.cout,
                        bias: bias.as_ptr().add(c0),
                        out: out_img.as_mut_ptr().add((oy * s.out_w + xs0) * s.cout + c0),
                        relu: matches!(then, Epilogue::Relu),
                        gate: if gate_img.is_null() {
                            gate_img
                        } else {
                            gate_img.add((oy * s.out_w + xs0) * s.cout + c0)
                        },
                    };
                    match p {
                        6 => forward_block::<6>(&a),
                        5 => forward_block::<5>(&a),
                        4 => forward_block::<4>(&a),
                        _ => forward_block::<1>(&a),
                    }
                    x0 += p;
                }
            }
        }
    }
}

/// One forward register block: `P` output pixels × 16 channels.
struct Block<'a> {
    inp: *const f32,
    pix_stride: usize,
    window: &'a [usize],
    cin: usize,
    w: *const f32,
    cout: usize,
    bias: *const f32,
    out: *mut f32,
    relu: bool,
    /// Where not null: each output is kept where this (same layout) is positive, else 0.
    gate: *const f32,
}

#[inline]
#[target_feature(enable = "avx2,fma")]
unsafe fn forward_block<const P: usize>(a: &Block) {
    let b = [_mm256_loadu_ps(a.bias), _mm256_loadu_ps(a.bias.add(8))];
    let mut acc = [b; P];
    let mut w = a.w;
    for &off in a.window {
        let mut x = a.inp.add(off);
        for _ in 0..a.cin {
            let w0 = _mm256_loadu_ps(w);
            let w1 = _mm256_loadu_ps(w.add(8));
            for (p, acc_p) in acc.iter_mut().enumerate() {
                let xb = _mm256_broadcast_ss(&*x.add(p * a.pix_stride));
                acc_p[0] = _mm256_fmadd_ps(xb, w0, acc_p[0]);
                acc_p[1] = _mm256_fmadd_ps(xb, w1, acc_p[1]);
            }
            x = x.add(1);
            w = w.add(a.cout);
        }
    }
    let zero = _mm256_setzero_ps();
    for (p, acc_p) in acc.iter().enumerate() {
        for (j, &v) in acc_p.iter().enumerate() {
            let at = p * a.cout + 8 * j;
            let v = if a.relu {
                _mm256_max_ps(v, zero)
            } else if !a.gate.is_null() {
                let open = _mm256_cmp_ps::<_CMP_GT_OQ>(_mm256_loadu_ps(a.gate.add(at)), zero);
                _mm256_and_ps(v, open)
            } else {
                v
            };
            _mm256_storeu_ps(a.out.add(at), v);
        }
    }
}

/// `dw[tap][co] += Σ_{n, oy, ox} x[n][oy·s + ky][ox·s + kx][ci] · dy[n][oy][ox][co]` over the
/// images of `x` and `dy`, for the taps whose input offsets `taps` lists (padded to a multiple
/// of [`TAP_BLOCK`]; `dw` has a row per entry of `taps`), and the bias gradient
/// `db[co] += Σ_{n, oy, ox} dy[n][oy][ox][co]` while each gradient row is in L1.
///
/// # Safety
/// The CPU has AVX2 and FMA; `x` and `dy` hold the same number of whole images; every entry
/// of `taps` is an offset within an input window; `dw` is `taps.len() × cout`, `db` `cout`.
#[target_feature(enable = "avx2,fma")]
pub unsafe fn weight_grad(
    s: &ConvShape,
    x: &[f32],
    dy: &[f32],
    taps: &[usize],
    dw: &mut [f32],
    db: &mut [f32],
) {
    let pix_stride = s.stride * s.cin;
    for (img, dy_img) in x.chunks_exact(s.in_len()).zip(dy.chunks_exact(s.out_len())) {
        // One output row at a time: its gradient rows and the input rows under it stay in L1
        // while every tap block runs over them.
        for oy in 0..s.out_h {
            let x_row = img.as_ptr().add(oy * s.stride * s.in_w * s.cin);
            let dy_row = dy_img.as_ptr().add(oy * s.out_w * s.cout);
            for c0 in (0..s.cout).step_by(16) {
                for (t0, tap_block) in taps.chunks_exact(TAP_BLOCK).enumerate() {
                    let o: [usize; TAP_BLOCK] = std::array::from_fn(|j| tap_block[j]);
                    let acc_at = dw.as_mut_ptr().add(t0 * TAP_BLOCK * s.cout + c0);
                    let mut acc = [[_mm256_setzero_ps(); 2]; TAP_BLOCK];
                    for (j, acc_j) in acc.iter_mut().enumerate() {
                        acc_j[0] = _mm256_loadu_ps(acc_at.add(j * s.cout));
                        acc_j[1] = _mm256_loadu_ps(acc_at.add(j * s.cout + 8));
                    }
                    let mut xp = x_row;
                    let mut dp = dy_row.add(c0);
                    for _ in 0..s.out_w {
                        let d0 = _mm256_loadu_ps(dp);
                        let d1 = _mm256_loadu_ps(dp.add(8));
                        for (j, acc_j) in acc.iter_mut().enumerate() {
                            let xb = _mm256_broadcast_ss(&*xp.add(o[j]));
                            acc_j[0] = _mm256_fmadd_ps(xb, d0, acc_j[0]);
                            acc_j[1] = _mm256_fmadd_ps(xb, d1, acc_j[1]);
                        }
                        xp = xp.add(pix_stride);
                        dp = dp.add(s.cout);
                    }
                    for (j, acc_j) in acc.iter().enumerate() {
                        _mm256_storeu_ps(acc_at.add(j * s.cout), acc_j[0]);
                        _mm256_storeu_ps(acc_at.add(j * s.cout + 8), acc_j[1]);
                    }
                }
            }
            let dy_pixels = std::slice::from_raw_parts(dy_row, s.out_w * s.cout);
            for pixel in dy_pixels.chunks_exact(s.cout) {
                for (d, g) in db.iter_mut().zip(pixel) {
                    *d += g;
                }
            }
        }
    }
}
