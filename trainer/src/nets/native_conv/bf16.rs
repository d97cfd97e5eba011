//! The encoder's weight gradients in bf16 on CPUs with AVX512-BF16 (inputs and output
//! gradients bf16, sums f32 as libtorch's), and the bf16 gradient's way back through the
//! last ReLU.
//!
//! Why: with bf16 compute, oneDNN's forward convolutions run near the bf16 peak but its weight
//! gradients well below it, and conv 1's (9 input channels, stride 2) at ≈ 7 % of it
//! (trainer issue #28). The input gradients stay libtorch's (`conv_transpose2d`, the same
//! oneDNN kernel autograd calls).

use tch::{Device, Kind, Tensor};

#[cfg(target_arch = "x86_64")]
use super::avx512bf16;
use super::{
    channels_last_to_planar, data, gate_to_channels_last, over_images, relu_grad_shape, threads,
    weight_grad_batch, ConvShape, NativeConvError,
};

/// Whether this CPU runs the bf16 kernels (AVX-512F and AVX512-BF16).
pub fn available() -> bool {
    crate::device::cpu_has_avx512_bf16()
}

/// `x` rounded to the nearest bf16 (ties to even), as libtorch casts; NaN stays NaN.
pub(super) fn bf16_bits(x: f32) -> u16 {
    let bits = x.to_bits();
    if x.is_nan() {
        return ((bits >> 16) | 0x40) as u16;
    }
    ((bits + 0x7fff + ((bits >> 16) & 1)) >> 16) as u16
}

/// The bf16 bits of a contiguous bf16 CPU tensor.
fn bits(t: &Tensor) -> Result<&[u16], NativeConvError> {
    if t.kind() != Kind::BFloat16 || t.device() != Device::Cpu || !t.is_contiguous() {
        return Err(NativeConvError::Tensor(format!(
            "needs a contiguous bf16 CPU tensor, got {:?} on {:?} (contiguous: {})",
            t.kind(),
            t.device(),
            t.is_contiguous()
        )));
    }
    // SAFETY: `t` is a contiguous bf16 CPU tensor (checked), so its storage holds `numel`
    // 16-bit values from `data_ptr`; the slice borrows `t`, which keeps the storage alive,
    // and no mutable view of it exists while the kernels read it.
    Ok(unsafe { std::slice::from_raw_parts(t.data_ptr() as *const u16, t.numel()) })
}

/// The gradients of the weights, PyTorch's `[cout, cin, k, k]` in f32, and of the bias
/// (`[cout]`, f32), from the bf16 input `x` (`[B, in_h, in_w, cin]`) and bf16 output gradient
/// `dy` (`[B, out_h, out_w, cout]`).
///
/// Each thread interleaves two images at a time (inputs and gradients) into scratch that
/// stays in cache and sums their products in f32 (an odd batch's last image is paired with
/// zeros).
pub fn weight_grad(
    s: &ConvShape,
    x: &Tensor,
    dy: &Tensor,
) -> Result<(Tensor, Tensor), NativeConvError> {
    if !available() {
        return Err(NativeConvError::Unsupported);
    }
    let batch = weight_grad_batch(s, x, dy)?;
    let (input, grad) = (bits(x)?, bits(dy)?);
    #[cfg(target_arch = "x86_64")]
    {
        let vectors = avx512bf16::tap_vectors(s);
        let (in_len, out_len) = (s.in_len(), s.out_len());
        let zeros = vec![0u16; in_len.max(out_len)];
        let pairs = batch.div_ceil(2);
        let parts = over_images(pairs, threads(), |first, n| {
            // 16 words past the input image: the last tap vector's dropped lanes read them.
            let mut x_pair = vec![0u32; in_len + 16];
            let mut dy_pair = vec![0u32; out_len];
            let mut dw = vec![0.0f32; vectors.len() * s.cout * 16];
            let mut db = vec![0.0f32; s.cout];
            for pair in first..first + n {
                let (a, b) = (2 * pair, 2 * pair + 1);
                let image = |data, len, i| image_or_zeros(data, &zeros, len, i, batch);
                // SAFETY: the CPU has AVX-512F and AVX512-BF16 (`available`); the pair buffers
                // hold one interleaved image each (the input's with 16 words to spare), the
                // tap vectors are this shape's, `dw` is `vectors × cout × 16` and `db` `cout`,
                // and `cout` is a multiple of 16 (checked above).
                unsafe {
                    avx512bf16::interleave(
                        image(input, in_len, a),
                        image(input, in_len, b),
                        &mut x_pair,
                    );
                    avx512bf16::interleave(
                        image(grad, out_len, a),
                        image(grad, out_len, b),
                        &mut dy_pair,
                    );
                    avx512bf16::weight_grad(s, &x_pair, &dy_pair, &vectors, &mut dw, &mut db);
                }
            }
            (dw, db)
        });
        Ok(to_torch_layout(s, &vectors, &parts))
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = (input, grad);
        Err(NativeConvError::Unsupported)
    }
}

/// Image `i` of `len` values of a batch of `batch` in `data`, or zeros past its end.
fn image_or_zeros<'a>(
    data: &'a [u16],
    zeros: &'a [u16],
    len: usize,
    i: usize,
    batch: usize,
) -> &'a [u16] {
    if i < batch {
        &data[i * len..][..len]
    } else {
        &zeros[..len]
    }
}

/// The threads' sums, `[vector][cout][16 lanes]` each, added up as PyTorch's `[cout][cin][k][k]`
/// (and the bias sums as `[cout]`).
#[cfg(target_arch = "x86_64")]
fn to_torch_layout(
    s: &ConvShape,
    vectors: &[(usize, usize)],
    parts: &[(Vec<f32>, Vec<f32>)],
) -> (Tensor, Tensor) {
    let k = s.kernel;
    let row = k * s.cin;
    // The real vectors (the rest pad the last register block and repeat the first).
    let real = k * row.div_ceil(16);
    let mut torch_layout = vec![0.0f32; s.cout * row * k];
    let mut bias = vec![0.0f32; s.cout];
    for (dw, db) in parts {
        for (v, &(offset, ky)) in vectors.iter().enumerate().take(real) {
            let first = offset - ky * s.in_w * s.cin;
            for co in 0..s.cout {
                let lanes = &dw[(v * s.cout + co) * 16..][..16];
                for (lane, &sum) in lanes.iter().enumerate() {
                    let r = first + lane;
                    if r < row {
                        let (kx, ci) = (r / s.cin, r % s.cin);
                        torch_layout[((co * s.cin + ci) * k + ky) * k + kx] += sum;
                    }
                }
            }
        }
        for (sum, part) in bias.iter_mut().zip(db) {
            *sum += part;
        }
    }
    let dw =
        Tensor::from_slice(&torch_layout).view([s.cout as i64, s.cin as i64, k as i64, k as i64]);
    (dw, Tensor::from_slice(&bias))
}

/// `dy[n][y][x][c] = bf16(dh[n][(c·H + y)·W + x])` where `last[n][y][x][c] > 0`, else 0: the
/// f32 gradient of the encoder's output (flattened in NCHW order) back through the last ReLU
/// of the bf16 `last` (`[B, H, W, C]`), as the bf16 channels-last gradient the kernels take
/// (libtorch's cast, round to nearest even).
pub fn relu_grad_to_channels_last(dh: &Tensor, last: &Tensor) -> Result<Tensor, NativeConvError> {
    let (pixels, channels) = relu_grad_shape(dh, last)?;
    let (src, gate) = (data(dh)?, bits(last)?);
    let out = Tensor::empty(last.size().as_slice(), (Kind::BFloat16, Device::Cpu));
    // SAFETY: `out` is a fresh contiguous bf16 CPU tensor of `numel` 16-bit values that no
    // other tensor shares; this slice is the only view of its storage until its last use
    // below, and `out` outlives it.
    let out_bits =
        unsafe { std::slice::from_raw_parts_mut(out.data_ptr() as *mut u16, out.numel()) };
    // Positive bf16 bits are positive as i16 (a NaN passes, as in libtorch's
    // `threshold_backward`).
    gate_to_channels_last(src, gate, out_bits, pixels, channels, |g, x| {
        if x as i16 > 0 {
            bf16_bits(g)
        } else {
            0
        }
    });
    Ok(out)
}

/// The encoder's output `h`: the bf16 `last` (`[B, H, W, C]`) as f32, flattened in NCHW order
/// (`[B, C·H·W]`), in one pass (libtorch's cast and NCHW copy took two, through a 40 MB f32
/// tensor at the encoder's shapes).
pub fn planar_f32(last: &Tensor) -> Result<Tensor, NativeConvError> {
    let size = last.size();
    let [b, h, w, c] = size[..] else {
        return Err(NativeConvError::Shape(format!(
            "an encoder output of {size:?}, not [B, H, W, C]"
        )));
    };
    let src = bits(last)?;
    let mut out = Tensor::empty([b, c * h * w], (Kind::Float, Device::Cpu));
    channels_last_to_planar(
        src,
        super::data_mut(&mut out)?,
        (h * w) as usize,
        c as usize,
        |x| f32::from_bits(u32::from(x) << 16),
    );
    Ok(out)
}
