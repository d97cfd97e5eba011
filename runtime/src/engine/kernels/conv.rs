//! 2-D convolution, direct (no im2col buffer), writing channels-last output.
//!
//! The output of every convolution is stored pixel-major (`[H][W][C_pad]`, `C_pad` the
//! output channels rounded up to 16), so one output pixel's channels are contiguous and fit
//! whole 512-bit vectors. The input is read through strides, so the same kernel reads the
//! model's planar `[C][H][W]` input and the previous convolution's pixel-major output.
//!
//! The AVX-512 kernel keeps a block of `P` output pixels × `CB` 16-channel vectors in
//! registers (up to 28 accumulators) and streams the taps (ky, kx, ci): per tap it loads
//! `CB` weight vectors and broadcasts `P` input values, for `P·CB` fused multiply-adds.
//! Padding is applied beforehand by the program (a padded copy), so the kernel has no
//! bounds checks.

use std::ops::Range;

use super::{Activation, Isa};

/// Shape of one convolution (padding already applied to the input).
#[derive(Debug, Clone)]
pub struct ConvGeometry {
    /// Input channels.
    pub cin: usize,
    /// Input height and width (after padding).
    pub in_hw: (usize, usize),
    /// Input strides in floats: (channel, row, column).
    pub in_strides: (usize, usize, usize),
    /// Output channels.
    pub cout: usize,
    /// Output channels rounded up to a multiple of 16: the output's pixel stride.
    pub cout_pad: usize,
    /// Kernel height and width.
    pub kernel: (usize, usize),
    /// Strides (y, x).
    pub stride: (usize, usize),
    /// Dilations (y, x).
    pub dilation: (usize, usize),
    /// Output height and width.
    pub out_hw: (usize, usize),
}

impl ConvGeometry {
    /// Input offset of each tap (ky, kx, ci), in the packing order of the weights.
    pub fn tap_offsets(&self) -> Vec<isize> {
        let (cs, ys, xs) = self.in_strides;
        let mut taps = Vec::with_capacity(self.kernel.0 * self.kernel.1 * self.cin);
        for ky in 0..self.kernel.0 {
            for kx in 0..self.kernel.1 {
                for ci in 0..self.cin {
                    taps.push(
                        (ky * self.dilation.0 * ys + kx * self.dilation.1 * xs + ci * cs) as isize,
                    );
                }
            }
        }
        taps
    }

    /// Input offset of each kernel position (ky, kx), channel 0.
    pub fn window_offsets(&self) -> Vec<usize> {
        let (_, ys, xs) = self.in_strides;
        (0..self.kernel.0)
            .flat_map(|ky| {
                (0..self.kernel.1)
                    .map(move |kx| ky * self.dilation.0 * ys + kx * self.dilation.1 * xs)
            })
            .collect()
    }

    /// Number of floats the output occupies.
    pub fn out_len(&self) -> usize {
        self.out_hw.0 * self.out_hw.1 * self.cout_pad
    }
}

/// A convolution ready to run: geometry, packed weights, bias, fused activation.
#[derive(Debug, Clone)]
pub struct PackedConv {
    /// Shape.
    pub geom: ConvGeometry,
    /// Weights as `[tap][cout_pad]` (taps in [`ConvGeometry::tap_offsets`] order), zero in
    /// the padding channels.
    pub weights: Vec<f32>,
    /// Bias, `cout_pad` long (zero padded).
    pub bias: Vec<f32>,
    /// Input offset of each tap.
    pub taps: Vec<isize>,
    /// Input offset of each kernel position (the taps without the channel).
    pub window: Vec<usize>,
    /// Applied to the output.
    pub act: Activation,
}

impl PackedConv {
    /// Packs ONNX weights `[cout][cin][kh][kw]` (one group) and an optional bias.
    pub fn new(geom: ConvGeometry, onnx_w: &[f32], bias: Option<&[f32]>) -> Self {
        let (kh, kw) = geom.kernel;
        let ntaps = kh * kw * geom.cin;
        let mut weights = vec![0.0; ntaps * geom.cout_pad];
        for co in 0..geom.cout {
            for ci in 0..geom.cin {
                for ky in 0..kh {
                    for kx in 0..kw {
                        let tap = (ky * kw + kx) * geom.cin + ci;
                        weights[tap * geom.cout_pad + co] =
                            onnx_w[((co * geom.cin + ci) * kh + ky) * kw + kx];
                    }
                }
            }
        }
        let mut b = vec![0.0; geom.cout_pad];
        if let Some(bias) = bias {
            b[..geom.cout].copy_from_slice(bias);
        }
        let taps = geom.tap_offsets();
        let window = geom.window_offsets();
        PackedConv {
            geom,
            weights,
            bias: b,
            taps,
            window,
            act: Activation::None,
        }
    }

    /// Runs the convolution from `input` into `out` (`out_len()` floats, pixel-major) with
    /// the process's kernel path ([`super::isa`]).
    pub fn run(&self, input: &[f32], out: &mut [f32]) {
        self.run_on(super::isa(), input, out);
    }

    /// Runs on a given path (which must be available: checked, falling back to portable).
    pub fn run_on(&self, isa: Isa, input: &[f32], out: &mut [f32]) {
        self.run_rows(isa, input, out, 0..self.geom.out_hw.0);
    }

    /// Floats of output one output row takes.
    pub fn row_len(&self) -> usize {
        self.geom.out_hw.1 * self.geom.cout_pad
    }

    /// Computes output rows `rows` only, into `out`, which holds just those rows (`rows.len()
    /// · row_len()` floats): what one thread of a team computes.
    pub fn run_rows(&self, isa: Isa, input: &[f32], out: &mut [f32], rows: Range<usize>) {
        let g = &self.geom;
        let last_pixel = (g.out_hw.0 - 1) * g.stride.0 * g.in_strides.1
            + (g.out_hw.1 - 1) * g.stride.1 * g.in_strides.2;
        let max_tap = self.taps.iter().copied().max().unwrap_or(0) as usize;
        assert!(
            input.len() > last_pixel + max_tap,
            "conv input too short for its geometry"
        );
        assert!(rows.end <= g.out_hw.0, "conv rows beyond the output");
        assert!(
            out.len() >= rows.len() * self.row_len(),
            "conv output too short"
        );
        #[cfg(target_arch = "x86_64")]
        match isa {
            Isa::Avx512 if isa.available() => {
                // SAFETY: AVX-512F is present (checked), and the asserts above bound every
                // input read (pixel offsets + tap offsets) and output write (the rows asked).
                unsafe { avx512::run(self, input, out, rows) };
                return;
            }
            Isa::Avx2 if isa.available() => {
                // SAFETY: AVX2 and FMA are present (checked); reads and writes are bounded
                // by the asserts above, as for AVX-512.
                unsafe { avx2::run(self, input, out, rows) };
                return;
            }
            _ => {}
        }
        let _ = isa;
        self.portable_rows(input, out, rows);
    }

    /// The portable path (and the reference the AVX-512 path is tested against).
    pub fn run_portable(&self, input: &[f32], out: &mut [f32]) {
        self.portable_rows(input, out, 0..self.geom.out_hw.0);
    }

    fn portable_rows(&self, input: &[f32], out: &mut [f32], rows: Range<usize>) {
        let g = &self.geom;
        let (_, ys, xs) = g.in_strides;
        let cp = g.cout_pad;
        let first = rows.start;
        for oy in rows {
            for ox in 0..g.out_hw.1 {
                let base = oy * g.stride.0 * ys + ox * g.stride.1 * xs;
                let acc = &mut out[((oy - first) * g.out_hw.1 + ox) * cp..][..cp];
                acc.copy_from_slice(&self.bias);
                for (t, &off) in self.taps.iter().enumerate() {
                    let x = input[base + off as usize];
                    let w = &self.weights[t * cp..][..cp];
                    for (a, &w) in acc.iter_mut().zip(w) {
                        *a += x * w;
                    }
                }
                self.act.apply(&mut acc[..g.cout]);
            }
        }
    }
}

/// One block of output pixels × channels for the SIMD kernels: where its input, weights,
/// bias and output start, and the strides between them.
#[cfg(target_arch = "x86_64")]
struct Block<'a> {
    inp: *const f32,
    pix_stride: usize,
    window: &'a [usize],
    cin: usize,
    chan_stride: usize,
    w: *const f32,
    w_stride: usize,
    bias: *const f32,
    out: *mut f32,
    out_stride: usize,
    relu: bool,
}

/// Of the pixel-block sizes `blocks`, the one computing the fewest pixels for a row of
/// `width` (the last block of a row overlaps the previous one), or 1 for rows narrower than
/// every block. (The trainer's native convolutions block their rows the same way.)
pub fn block_for(width: usize, blocks: &[usize]) -> usize {
    blocks
        .iter()
        .copied()
        .filter(|&p| p <= width)
        .min_by_key(|&p| (width.div_ceil(p) * p, usize::MAX - p))
        .unwrap_or(1)
}

#[cfg(target_arch = "x86_64")]
mod avx512 {
    //! Register budget (32 zmm): `P·CB` accumulators + `CB` weight vectors + the `P`
    //! broadcasts the compiler keeps live (folded into the multiply-add when `CB` is 1).
    //! CB=1: P≤14; CB=2: P≤9 (18+2+9=29); CB=4: P≤5 (20+4+5=29). Larger blocks spill
    //! accumulators to the stack, which costs more than the extra weight loads.
    //!
    //! The input distance between neighbouring output pixels (`PS`, in floats) is a
    //! compile-time constant for the common layouts (planar stride 1 or 2, channels-last
    //! with 16/32/64 channels), so every broadcast address is `base + tap + constant` and
    //! the loop needs two address registers whatever `P`. Other strides use the same kernel
    //! with a run-time distance.
    use super::{block_for, Activation, Block, PackedConv};
    use std::arch::x86_64::*;
    use std::ops::Range;

    /// Pixel-block sizes tried for a chunk of `cb` vectors, largest first.
    fn blocks(cb: usize) -> &'static [usize] {
        match cb {
            1 => &[14, 13, 12],
            2 => &[9, 8, 7],
            _ => &[5, 4],
        }
    }

    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn run(
        conv: &PackedConv,
        input: &[f32],
        out: &mut [f32],
        rows: Range<usize>,
    ) {
        let g = &conv.geom;
        let (_, ys, xs) = g.in_strides;
        let vecs = g.cout_pad / 16;
        let ow = g.out_hw.1;
        let pix_stride = g.stride.1 * xs;
        let mut c0 = 0;
        while c0 < vecs {
            let cb = match vecs - c0 {
                n if n >= 4 => 4,
                n if n >= 2 => 2,
                _ => 1,
            };
            let p = block_for(ow, blocks(cb));
            for oy in rows.clone() {
                let mut x0 = 0;
                while x0 < ow {
                    // Overlap the last block with the previous one rather than run a
                    // narrower tail; the recomputed pixels get the same values.
                    let xs0 = if x0 + p > ow { ow - p } else { x0 };
                    let args = Block {
                        inp: input.as_ptr().add(oy * g.stride.0 * ys + xs0 * pix_stride),
                        pix_stride,
                        window: &conv.window,
                        cin: g.cin,
                        chan_stride: g.in_strides.0,
                        w: conv.weights.as_ptr().add(c0 * 16),
                        w_stride: g.cout_pad,
                        bias: conv.bias.as_ptr().add(c0 * 16),
                        out: out
                            .as_mut_ptr()
                            .add(((oy - rows.start) * ow + xs0) * g.cout_pad + c0 * 16),
                        out_stride: g.cout_pad,
                        relu: conv.act == Activation::Relu,
                    };
                    dispatch(cb, p, &args);
                    x0 += p;
                }
            }
            c0 += cb;
        }
        if !matches!(conv.act, Activation::None | Activation::Relu) {
            for px in 0..rows.len() * ow {
                conv.act.apply(&mut out[px * g.cout_pad..][..g.cout]);
            }
        }
    }

    /// Picks the instantiation for (pixel stride, CB, P); `0` as the stride constant means
    /// "read it at run time".
    macro_rules! by_stride {
        ($a:expr, $cb:literal, $p:literal) => {
            match $a.pix_stride {
                1 => block::<$p, $cb, 1>($a),
                2 => block::<$p, $cb, 2>($a),
                16 => block::<$p, $cb, 16>($a),
                32 => block::<$p, $cb, 32>($a),
                64 => block::<$p, $cb, 64>($a),
                _ => block::<$p, $cb, 0>($a),
            }
        };
    }

    #[target_feature(enable = "avx512f")]
    unsafe fn dispatch(cb: usize, p: usize, a: &Block) {
        match (cb, p) {
            (1, 14) => by_stride!(a, 1, 14),
            (1, 13) => by_stride!(a, 1, 13),
            (1, 12) => by_stride!(a, 1, 12),
            (1, _) => by_stride!(a, 1, 1),
            (2, 9) => by_stride!(a, 2, 9),
            (2, 8) => by_stride!(a, 2, 8),
            (2, 7) => by_stride!(a, 2, 7),
            (2, _) => by_stride!(a, 2, 1),
            (_, 5) => by_stride!(a, 4, 5),
            (_, 4) => by_stride!(a, 4, 4),
            _ => by_stride!(a, 4, 1),
        }
    }

    #[inline]
    #[target_feature(enable = "avx512f")]
    unsafe fn block<const P: usize, const CB: usize, const PS: usize>(a: &Block) {
        let ps = if PS == 0 { a.pix_stride } else { PS };
        let mut acc = [[_mm512_setzero_ps(); CB]; P];
        for (j, v) in acc[0].iter_mut().enumerate() {
            *v = _mm512_loadu_ps(a.bias.add(16 * j));
        }
        for p in 1..P {
            acc[p] = acc[0];
        }
        // Taps in weight order (ky, kx, ci): one pointer walks the channels of each kernel
        // position, so every broadcast address is that pointer plus a constant.
        let mut w = a.w;
        for &off in a.window {
            let mut x = a.inp.add(off);
            for _ in 0..a.cin {
                let mut wv = [_mm512_setzero_ps(); CB];
                for (j, v) in wv.iter_mut().enumerate() {
                    *v = _mm512_loadu_ps(w.add(16 * j));
                }
                for (p, acc_p) in acc.iter_mut().enumerate() {
                    let xb = _mm512_set1_ps(*x.add(p * ps));
                    for j in 0..CB {
                        acc_p[j] = _mm512_fmadd_ps(xb, wv[j], acc_p[j]);
                    }
                }
                x = x.add(a.chan_stride);
                w = w.add(a.w_stride);
            }
        }
        let zero = _mm512_setzero_ps();
        for (p, acc_p) in acc.iter().enumerate() {
            for (j, &v) in acc_p.iter().enumerate() {
                let v = if a.relu { _mm512_max_ps(v, zero) } else { v };
                _mm512_storeu_ps(a.out.add(p * a.out_stride + 16 * j), v);
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    //! The AVX-512 kernel's scheme with 8-float vectors and 16 registers: a block of `P`
    //! output pixels × one 16-channel group (two vectors) in `2·P` accumulators, plus the two
    //! weight vectors and one broadcast: P ≤ 6 (12 + 2 + 1 = 15 registers).
    use super::{block_for, Activation, Block, PackedConv};
    use std::arch::x86_64::*;
    use std::ops::Range;

    const BLOCKS: [usize; 3] = [6, 5, 4];

    #[target_feature(enable = "avx2,fma")]
    pub(super) unsafe fn run(
        conv: &PackedConv,
        input: &[f32],
        out: &mut [f32],
        rows: Range<usize>,
    ) {
        let g = &conv.geom;
        let (_, ys, xs) = g.in_strides;
        let groups = g.cout_pad / 16;
        let ow = g.out_hw.1;
        let pix_stride = g.stride.1 * xs;
        let p = block_for(ow, &BLOCKS);
        for c0 in 0..groups {
            for oy in rows.clone() {
                let mut x0 = 0;
                while x0 < ow {
                    let xs0 = if x0 + p > ow { ow - p } else { x0 };
                    let args = Block {
                        inp: input.as_ptr().add(oy * g.stride.0 * ys + xs0 * pix_stride),
                        pix_stride,
                        window: &conv.window,
                        cin: g.cin,
                        chan_stride: g.in_strides.0,
                        w: conv.weights.as_ptr().add(c0 * 16),
                        w_stride: g.cout_pad,
                        bias: conv.bias.as_ptr().add(c0 * 16),
                        out: out
                            .as_mut_ptr()
                            .add(((oy - rows.start) * ow + xs0) * g.cout_pad + c0 * 16),
                        out_stride: g.cout_pad,
                        relu: conv.act == Activation::Relu,
                    };
                    match p {
                        6 => block::<6>(&args),
                        5 => block::<5>(&args),
                        4 => block::<4>(&args),
                        _ => block::<1>(&args),
                    }
                    x0 += p;
                }
            }
        }
        if !matches!(conv.act, Activation::None | Activation::Relu) {
            for px in 0..rows.len() * ow {
                conv.act.apply(&mut out[px * g.cout_pad..][..g.cout]);
            }
        }
    }

    #[inline]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn block<const P: usize>(a: &Block) {
        let ps = a.pix_stride;
        let b = [_mm256_loadu_ps(a.bias), _mm256_loadu_ps(a.bias.add(8))];
        let mut acc = [b; P];
        let mut w = a.w;
        for &off in a.window {
            let mut x = a.inp.add(off);
            for _ in 0..a.cin {
                let w0 = _mm256_loadu_ps(w);
                let w1 = _mm256_loadu_ps(w.add(8));
                for (p, acc_p) in acc.iter_mut().enumerate() {
                    let xb = _mm256_broadcast_ss(&*x.add(p * ps));
                    acc_p[0] = _mm256_fmadd_ps(xb, w0, acc_p[0]);
                    acc_p[1] = _mm256_fmadd_ps(xb, w1, acc_p[1]);
                }
                x = x.add(a.chan_stride);
                w = w.add(a.w_stride);
            }
        }
        let zero = _mm256_setzero_ps();
        for (p, acc_p) in acc.iter().enumerate() {
            for (j, &v) in acc_p.iter().enumerate() {
                let v = if a.relu { _mm256_max_ps(v, zero) } else { v };
                _mm256_storeu_ps(a.out.add(p * a.out_stride + 8 * j), v);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rand_vec(n: usize, seed: u64) -> Vec<f32> {
        crate::engine::test_values::uniform(n, seed, -0.5, 0.5)
    }

    /// Plain nested-loop reference over planar input, no packing.
    fn reference(
        x: &[f32],
        (c, h, w): (usize, usize, usize),
        wt: &[f32],
        b: &[f32],
        cout: usize,
        k: usize,
        s: usize,
    ) -> Vec<f32> {
        let (oh, ow) = ((h - k) / s + 1, (w - k) / s + 1);
        let mut out = vec![0.0; cout * oh * ow];
        for co in 0..cout {
            for oy in 0..oh {
                for ox in 0..ow {
                    let mut acc = b[co] as f64;
                    for ci in 0..c {
                        for ky in 0..k {
                            for kx in 0..k {
                                acc += (x[(ci * h + oy * s + ky) * w + ox * s + kx]
                                    * wt[((co * c + ci) * k + ky) * k + kx])
                                    as f64;
                            }
                        }
                    }
                    out[(co * oh + oy) * ow + ox] = (acc as f32).max(0.0);
                }
            }
        }
        out
    }

    fn check(c: usize, hw: usize, cout: usize, k: usize, s: usize) {
        let x = rand_vec(c * hw * hw, 1);
        let wt = rand_vec(cout * c * k * k, 2);
        let b = rand_vec(cout, 3);
        let o = (hw - k) / s + 1;
        let geom = ConvGeometry {
            cin: c,
            in_hw: (hw, hw),
            in_strides: (hw * hw, hw, 1),
            cout,
            cout_pad: cout.div_ceil(16) * 16,
            kernel: (k, k),
            stride: (s, s),
            dilation: (1, 1),
            out_hw: (o, o),
        };
        let mut conv = PackedConv::new(geom, &wt, Some(&b));
        conv.act = Activation::Relu;
        let want = reference(&x, (c, hw, hw), &wt, &b, cout, k, s);
        let cp = conv.geom.cout_pad;
        for isa in Isa::all_available() {
            let mut got = vec![f32::NAN; conv.geom.out_len()];
            conv.run_on(isa, &x, &mut got);
            for co in 0..cout {
                for px in 0..o * o {
                    let (g, w) = (got[px * cp + co], want[co * o * o + px]);
                    assert!((g - w).abs() < 1e-5, "{isa:?} co {co} px {px}: {g} vs {w}");
                }
            }
        }
    }

    #[test]
    fn matches_reference_on_drqv2_shapes() {
        check(9, 21, 32, 3, 2);
        check(32, 17, 32, 3, 1);
    }

    #[test]
    fn row_ranges_put_together_equal_the_whole_output() {
        let (c, hw, cout, k) = (32, 13, 48, 3);
        let o = hw - k + 1;
        let geom = ConvGeometry {
            cin: c,
            in_hw: (hw, hw),
            in_strides: (hw * hw, hw, 1),
            cout,
            cout_pad: 48,
            kernel: (k, k),
            stride: (1, 1),
            dilation: (1, 1),
            out_hw: (o, o),
        };
        let mut conv = PackedConv::new(geom, &rand_vec(cout * c * k * k, 4), None);
        conv.act = Activation::Other(crate::engine::kernels::elementwise::Unary::Tanh);
        let x = rand_vec(c * hw * hw, 5);
        let row = conv.row_len();
        for isa in Isa::all_available() {
            let mut whole = vec![f32::NAN; conv.geom.out_len()];
            conv.run_on(isa, &x, &mut whole);
            let mut parts = vec![f32::NAN; conv.geom.out_len()];
            for rows in [0..1, 1..5, 5..o] {
                let out = &mut parts[rows.start * row..rows.end * row];
                conv.run_rows(isa, &x, out, rows);
            }
            assert_eq!(whole, parts, "{isa:?}");
        }
    }

    #[test]
    fn matches_reference_on_odd_channel_counts_and_widths() {
        check(3, 9, 5, 3, 1); // one padded vector, narrow rows
        check(4, 30, 48, 2, 1); // three vectors: a chunk of 2 then 1
        check(2, 12, 80, 3, 3); // five vectors: 4 then 1
        check(1, 40, 16, 1, 1); // 1x1, wide rows: many blocks per row
    }
}
