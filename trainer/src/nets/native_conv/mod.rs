//! The encoder's convolutions on this crate's own CPU kernels (`conv_kernels = "native"`):
//! forward, weight gradient and input gradient of a convolution over a channels-last f32
//! batch, each thread taking a share of the batch's images.
//!
//! Why: on CPUs without native bf16 the update is f32 and nearly all of it is the encoder's
//! convolutions; there oneDNN's forwards run near the CPU's peak but its backwards well below
//! it, and on a 2-core AVX2 EPYC these kernels made the whole update 1.08–1.15× faster
//! (trainer README, "Our own convolution kernels on AVX2"). They hold 12 accumulators in
//! registers and stream the taps (forward) or the pixels (weight gradient); the input gradient
//! of a stride-1 convolution is the forward kernel over the zero-padded output gradient with
//! the kernel rotated by 180° and its channels swapped. Only AVX2 + FMA is written; other CPUs
//! use libtorch.

#[cfg(target_arch = "x86_64")]
mod avx2;
#[cfg(target_arch = "x86_64")]
mod avx512bf16;
pub mod bf16;

use tch::{Device, Kind, Tensor};

/// Taps per register block of the weight-gradient kernel.
const TAP_BLOCK: usize = 6;

/// One convolution's shape (no padding, square stride; input and output channels-last).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ConvShape {
    /// Input channels.
    pub cin: usize,
    /// Input height.
    pub in_h: usize,
    /// Input width.
    pub in_w: usize,
    /// Output channels (a multiple of 16).
    pub cout: usize,
    /// Kernel height and width.
    pub kernel: usize,
    /// Stride in both directions.
    pub stride: usize,
    /// Output height.
    pub out_h: usize,
    /// Output width.
    pub out_w: usize,
}

impl ConvShape {
    /// The shape of a `kernel`×`kernel` convolution with `stride` over `[in_h][in_w][cin]`.
    pub fn new(
        cin: usize,
        in_h: usize,
        in_w: usize,
        cout: usize,
        kernel: usize,
        stride: usize,
    ) -> Self {
        ConvShape {
            cin,
            in_h,
            in_w,
            cout,
            kernel,
            stride,
            out_h: (in_h - kernel) / stride + 1,
            out_w: (in_w - kernel) / stride + 1,
        }
    }

    /// Floats in one input image.
    pub fn in_len(&self) -> usize {
        self.in_h * self.in_w * self.cin
    }

    /// Floats in one output image.
    pub fn out_len(&self) -> usize {
        self.out_h * self.out_w * self.cout
    }

    /// Input offset of each kernel position (ky, kx), channel 0.
    fn window_offsets(&self) -> Vec<usize> {
        (0..self.kernel)
            .flat_map(|ky| (0..self.kernel).map(move |kx| (ky * self.in_w + kx) * self.cin))
            .collect()
    }

    /// Input offset of each tap (ky, kx, ci), padded with zeros (taps whose result is
    /// dropped) to whole register blocks of the weight-gradient kernel.
    fn padded_tap_offsets(&self) -> Vec<usize> {
        let mut taps: Vec<usize> = self
            .window_offsets()
            .into_iter()
            .flat_map(|w| (0..self.cin).map(move |ci| w + ci))
            .collect();
        taps.resize(taps.len().div_ceil(TAP_BLOCK) * TAP_BLOCK, 0);
        taps
    }

    fn taps(&self) -> usize {
        self.kernel * self.kernel * self.cin
    }

    /// The same convolution's input gradient, as a forward convolution of the output gradient
    /// padded by `kernel − 1` on every side.
    fn input_grad(&self) -> ConvShape {
        let pad = 2 * (self.kernel - 1);
        ConvShape::new(
            self.cout,
            self.out_h + pad,
            self.out_w + pad,
            self.cin,
            self.kernel,
            1,
        )
    }
}

/// Why the native kernels cannot run a request.
#[derive(Debug, thiserror::Error)]
pub enum NativeConvError {
    /// This CPU lacks the instructions.
    #[error("this CPU lacks AVX2 and FMA, which the native convolutions need; set conv_kernels = \"auto\" or \"libtorch\" (on a resumed run: --set conv_kernels=auto)")]
    Unsupported,
    /// A tensor is not what the kernels read or write (a bug in the caller).
    #[error("native convolution: {0}")]
    Tensor(String),
    /// A shape the kernels do not cover (a bug in the caller).
    #[error("native convolution: {0}")]
    Shape(String),
}

/// What the forward kernel does to each sum before storing it.
#[derive(Debug, Clone, Copy)]
pub enum Epilogue<'a> {
    /// Nothing.
    None,
    /// ReLU.
    Relu,
    /// Keeps it where the tensor of the output's layout holds a positive value, else 0: the
    /// backward of the ReLU that made that tensor, fused.
    Gate(&'a [f32]),
}

/// Whether this CPU runs the native kernels.
pub fn available() -> bool {
    crate::device::cpu_has_avx2_fma()
}

/// The f32 data of a contiguous CPU tensor.
fn data(t: &Tensor) -> Result<&[f32], NativeConvError> {
    check(t)?;
    // SAFETY: `t` is a contiguous f32 CPU tensor (checked), so its storage holds `numel`
    // floats from `data_ptr`; the slice borrows `t`, which keeps the storage alive, and no
    // mutable view of it exists while the kernels read it.
    Ok(unsafe { std::slice::from_raw_parts(t.data_ptr() as *const f32, t.numel()) })
}

/// The f32 data of a contiguous CPU tensor, to write.
fn data_mut(t: &mut Tensor) -> Result<&mut [f32], NativeConvError> {
    check(t)?;
    // SAFETY: as in `data`; `t` is borrowed mutably, and the tensors given here are fresh
    // outputs that share their storage with no other tensor.
    Ok(unsafe { std::slice::from_raw_parts_mut(t.data_ptr() as *mut f32, t.numel()) })
}

fn check(t: &Tensor) -> Result<(), NativeConvError> {
    if t.kind() != Kind::Float || t.device() != Device::Cpu || !t.is_contiguous() {
        return Err(NativeConvError::Tensor(format!(
            "needs a contiguous f32 CPU tensor, got {:?} on {:?} (contiguous: {})",
            t.kind(),
            t.device(),
            t.is_contiguous()
        )));
    }
    Ok(())
}

fn host(t: &Tensor) -> Result<Vec<f32>, NativeConvError> {
    Vec::<f32>::try_from(t.to_kind(Kind::Float).contiguous().flatten(0, -1))
        .map_err(|e| NativeConvError::Tensor(e.to_string()))
}

/// Calls `f(co, ci, ky, kx, i)` for every weight, `i` its index in PyTorch's
/// `[cout][cin][k][k]` layout.
fn each_weight(s: &ConvShape, mut f: impl FnMut(usize, usize, usize, usize, usize)) {
    let k = s.kernel;
    for co in 0..s.cout {
        for ci in 0..s.cin {
            for ky in 0..k {
                for kx in 0..k {
                    f(co, ci, ky, kx, ((co * s.cin + ci) * k + ky) * k + kx);
                }
            }
        }
    }
}

/// The index of weight (co, ci, ky, kx) in the forward kernel's `[tap = (ky, kx, ci)][cout]`.
fn forward_index(s: &ConvShape, co: usize, ci: usize, ky: usize, kx: usize) -> usize {
    ((ky * s.kernel + kx) * s.cin + ci) * s.cout + co
}

/// PyTorch's weights as the forward kernel's.
fn pack_forward(s: &ConvShape, w: &[f32]) -> Vec<f32> {
    let mut packed = vec![0.0; s.taps() * s.cout];
    each_weight(s, |co, ci, ky, kx, i| {
        packed[forward_index(s, co, ci, ky, kx)] = w[i]
    });
    packed
}

/// The weights of the input gradient as a forward convolution (see [`ConvShape::input_grad`]):
/// `packed[(ky, kx, co)][ci] = w[co][ci][k−1−ky][k−1−kx]`.
fn pack_input_grad(s: &ConvShape, w: &[f32]) -> Vec<f32> {
    let k = s.kernel;
    let mut packed = vec![0.0; s.taps() * s.cout];
    each_weight(s, |co, ci, ky, kx, i| {
        packed[(((k - 1 - ky) * k + (k - 1 - kx)) * s.cout + co) * s.cin + ci] = w[i]
    });
    packed
}

/// Splits `batch` images over `threads` scoped threads: `work(first_image, images)`.
fn over_images<R: Send>(
    batch: usize,
    threads: usize,
    work: impl Fn(usize, usize) -> R + Sync,
) -> Vec<R> {
    let threads = threads.clamp(1, batch.max(1));
    let per = batch.div_ceil(threads);
    std::thread::scope(|scope| {
        let work = &work;
        let handles: Vec<_> = (0..batch)
            .step_by(per)
            .skip(1)
            .map(|first| scope.spawn(move || work(first, per.min(batch - first))))
            .collect();
        // The calling thread takes the first share.
        let mut out = vec![work(0, per.min(batch))];
        out.extend(handles.into_iter().map(|h| match h.join() {
            Ok(r) => r,
            Err(panic) => std::panic::resume_unwind(panic),
        }));
        out
    })
}

/// Learner threads to use: libtorch's intra-op setting.
fn threads() -> usize {
    tch::get_num_threads().max(1) as usize
}

/// `act(conv(x) + bias)` for a channels-last batch `x` (`[B, in_h, in_w, cin]`, contiguous
/// f32) with PyTorch-layout `weight` `[cout, cin, k, k]`; returns `[B, out_h, out_w, cout]`.
pub fn forward(
    s: &ConvShape,
    x: &Tensor,
    weight: &Tensor,
    bias: &Tensor,
    relu: bool,
) -> Result<Tensor, NativeConvError> {
    let then = if relu { Epilogue::Relu } else { Epilogue::None };
    run_forward(s, x, &pack_forward(s, &host(weight)?), &host(bias)?, then)
}

fn run_forward(
    s: &ConvShape,
    x: &Tensor,
    packed: &[f32],
    bias: &[f32],
    then: Epilogue,
) -> Result<Tensor, NativeConvError> {
    if !available() {
        return Err(NativeConvError::Unsupported);
    }
    let batch = batch_of(s, x)?;
    if !s.cout.is_multiple_of(16) || bias.len() != s.cout || packed.len() != s.taps() * s.cout {
        return Err(NativeConvError::Shape(format!(
            "{s:?} with {} weights and {} biases",
            packed.len(),
            bias.len()
        )));
    }
    if let Epilogue::Gate(g) = then {
        if g.len() != batch * s.out_len() {
            return Err(NativeConvError::Shape(format!(
                "a gate of {} values for {batch} outputs of {s:?}",
                g.len()
            )));
        }
    }
    let mut out = Tensor::empty(
        [batch as i64, s.out_h as i64, s.out_w as i64, s.cout as i64],
        (Kind::Float, Device::Cpu),
    );
    let input = data(x)?;
    let output = data_mut(&mut out)?;
    let out_addr = output.as_mut_ptr() as usize;
    over_images(batch, threads(), |first, n| {
        let x = &input[first * s.in_len()..(first + n) * s.in_len()];
        // SAFETY: each call writes the disjoint range of whole output images `first..first+n`
        // of `output`, which outlives the scoped threads; no other reference writes it.
        let out = unsafe {
            std::slice::from_raw_parts_mut(
                (out_addr as *mut f32).add(first * s.out_len()),
                n * s.out_len(),
            )
        };
        let then = match then {
            Epilogue::Gate(g) => Epilogue::Gate(&g[first * s.out_len()..(first + n) * s.out_len()]),
            other => other,
        };
        // (Off x86-64 `available()` is false and nothing reaches here.)
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `available()` checked AVX2 and FMA; the slices (and the gate's) hold `n`
        // whole images and the weights and biases have the lengths checked above.
        unsafe {
            avx2::forward(s, x, packed, bias, then, out, 0..s.in_h)
        }
    });
    Ok(out)
}

/// The gradients of the weights, PyTorch's `[cout, cin, k, k]`, and of the bias (`[cout]`),
/// from the input `x` (`[B, in_h, in_w, cin]`) and the output gradient `dy`
/// (`[B, out_h, out_w, cout]`).
pub fn weight_grad(
    s: &ConvShape,
    x: &Tensor,
    dy: &Tensor,
) -> Result<(Tensor, Tensor), NativeConvError> {
    if !available() {
        return Err(NativeConvError::Unsupported);
    }
    let batch = weight_grad_batch(s, x, dy)?;
    let (input, grad) = (data(x)?, data(dy)?);
    let taps = s.padded_tap_offsets();
    let parts = over_images(batch, threads(), |first, n| {
        let mut dw = vec![0.0f32; taps.len() * s.cout];
        let mut db = vec![0.0f32; s.cout];
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `available()` checked AVX2 and FMA; `x` and `dy` hold the same `n` whole
        // images; every tap offset lies in a kernel window; `dw` is `taps × cout`.
        unsafe {
            avx2::weight_grad(
                s,
                &input[first * s.in_len()..(first + n) * s.in_len()],
                &grad[first * s.out_len()..(first + n) * s.out_len()],
                &taps,
                &mut dw,
                &mut db,
            )
        };
        (dw, db)
    });
    let k = s.kernel;
    let mut torch_layout = vec![0.0f32; s.taps() * s.cout];
    let mut bias = vec![0.0f32; s.cout];
    for (dw, db) in &parts {
        each_weight(s, |co, ci, ky, kx, i| {
            torch_layout[i] += dw[forward_index(s, co, ci, ky, kx)]
        });
        for (sum, part) in bias.iter_mut().zip(db) {
            *sum += part;
        }
    }
    let dw =
        Tensor::from_slice(&torch_layout).view([s.cout as i64, s.cin as i64, k as i64, k as i64]);
    Ok((dw, Tensor::from_slice(&bias)))
}

/// `dy[n][y][x][c] = dh[n][(c·H + y)·W + x]` where `last[n][y][x][c] > 0`, else 0: the gradient
/// of the encoder's output (flattened in NCHW order) back through the last ReLU, channels-last
/// as the kernels take it, in one pass (libtorch's permute, copy and mask took three).
pub fn relu_grad_to_channels_last(dh: &Tensor, last: &Tensor) -> Result<Tensor, NativeConvError> {
    let (pixels, channels) = relu_grad_shape(dh, last)?;
    let (src, gate) = (data(dh)?, data(last)?);
    let mut out = Tensor::empty(last.size().as_slice(), (Kind::Float, Device::Cpu));
    gate_to_channels_last(src, gate, data_mut(&mut out)?, pixels, channels, |g, x| {
        if x > 0.0 {
            g
        } else {
            0.0
        }
    });
    Ok(out)
}

/// (pixels, channels) of a ReLU output `last` (`[B, H, W, C]`) whose flattened NCHW gradient
/// is `dh` (`[B, C·H·W]`).
fn relu_grad_shape(dh: &Tensor, last: &Tensor) -> Result<(usize, usize), NativeConvError> {
    let size = last.size();
    let [b, h, w, c] = size[..] else {
        return Err(NativeConvError::Shape(format!(
            "a ReLU output of {size:?}, not [B, H, W, C]"
        )));
    };
    if dh.size() != [b, h * w * c] {
        return Err(NativeConvError::Shape(format!(
            "a gradient of {:?} for a ReLU output of {size:?}",
            dh.size()
        )));
    }
    Ok(((h * w) as usize, c as usize))
}

/// `out[n][p][c] = through(src[n][c][p], gate[n][p][c])` over images of `pixels × channels`:
/// a planar (NCHW) gradient to channels-last, through its ReLU, over libtorch's threads.
fn gate_to_channels_last<G: Copy + Sync, O: Send>(
    src: &[f32],
    gate: &[G],
    out: &mut [O],
    pixels: usize,
    channels: usize,
    through: impl Fn(f32, G) -> O + Sync,
) {
    let image = pixels * channels;
    over_output_images(out, image, threads(), |first, chunk| {
        for (k, out_img) in chunk.chunks_exact_mut(image).enumerate() {
            let n = first + k;
            let (src, gate) = (&src[n * image..][..image], &gate[n * image..][..image]);
            // Pixel blocks: the block of output written channel by channel stays in L1.
            for p0 in (0..pixels).step_by(64) {
                let p1 = (p0 + 64).min(pixels);
                for ch in 0..channels {
                    let plane = &src[ch * pixels..][p0..p1];
                    for (p, &g) in (p0..p1).zip(plane) {
                        let at = p * channels + ch;
                        out_img[at] = through(g, gate[at]);
                    }
                }
            }
        }
    });
}

/// `out[n][c][p] = cast(src[n][p][c])` over images of `pixels × channels`: channels-last to
/// planar (NCHW), over libtorch's threads.
fn channels_last_to_planar<T: Copy + Sync, O: Send>(
    src: &[T],
    out: &mut [O],
    pixels: usize,
    channels: usize,
    cast: impl Fn(T) -> O + Sync,
) {
    let image = pixels * channels;
    over_output_images(out, image, threads(), |first, chunk| {
        for (k, out_img) in chunk.chunks_exact_mut(image).enumerate() {
            let src = &src[(first + k) * image..][..image];
            // Pixel blocks: the block of input read channel by channel stays in L1.
            for p0 in (0..pixels).step_by(64) {
                let p1 = (p0 + 64).min(pixels);
                for ch in 0..channels {
                    let plane = &mut out_img[ch * pixels..][p0..p1];
                    for (p, o) in (p0..p1).zip(plane) {
                        *o = cast(src[p * channels + ch]);
                    }
                }
            }
        }
    });
}

/// Splits `out`, whole images of `image_len` values, over libtorch's threads as scoped
/// threads: `work(first_image, images)`.
fn over_output_images<T: Send>(
    out: &mut [T],
    image_len: usize,
    threads: usize,
    work: impl Fn(usize, &mut [T]) + Sync,
) {
    let batch = out.len() / image_len.max(1);
    let per = batch.div_ceil(threads.clamp(1, batch.max(1))).max(1);
    std::thread::scope(|scope| {
        let work = &work;
        let mut shares = out.chunks_mut(per * image_len).enumerate();
        let first = shares.next();
        let handles: Vec<_> = shares
            .map(|(i, share)| scope.spawn(move || work(i * per, share)))
            .collect();
        // The calling thread takes the first share.
        if let Some((_, share)) = first {
            work(0, share);
        }
        for h in handles {
            if let Err(panic) = h.join() {
                std::panic::resume_unwind(panic);
            }
        }
    });
}

/// The gradient of a stride-1 convolution's input, `[B, in_h, in_w, cin]`, from its output
/// gradient `dy` (`[B, out_h, out_w, cout]`) and PyTorch-layout `weight`; with `relu_output`
/// (the input itself, when a ReLU made it), the gradient before that ReLU instead.
///
/// Each thread pads one image of `dy` at a time into a scratch image that stays in cache
/// (rather than padding the whole batch in memory first) and skips the kernel rows that fall
/// on its zero border.
pub fn input_grad(
    s: &ConvShape,
    dy: &Tensor,
    weight: &Tensor,
    relu_output: Option<&Tensor>,
) -> Result<Tensor, NativeConvError> {
    if !available() {
        return Err(NativeConvError::Unsupported);
    }
    if s.stride != 1 || !s.cin.is_multiple_of(16) || !s.cout.is_multiple_of(16) {
        return Err(NativeConvError::Shape(format!(
            "input gradient of {s:?} (needs stride 1 and channels a multiple of 16)"
        )));
    }
    let size = dy.size();
    let batch = match size.as_slice() {
        [b, h, w, c] if [*h, *w, *c] == [s.out_h as i64, s.out_w as i64, s.cout as i64] => {
            *b as usize
        }
        _ => {
            return Err(NativeConvError::Shape(format!(
                "output gradient {size:?} for {s:?}"
            )))
        }
    };
    let gate = match relu_output {
        Some(x) => {
            if batch_of(s, x)? != batch {
                return Err(NativeConvError::Shape(format!(
                    "ReLU output {:?} for the input of {s:?}",
                    x.size()
                )));
            }
            Some(data(x)?)
        }
        None => None,
    };
    let g = s.input_grad();
    let pad = s.kernel - 1;
    let packed = pack_input_grad(s, &host(weight)?);
    let zero_bias = vec![0.0; s.cin];
    let grad = data(dy)?;
    let mut out = Tensor::empty(
        [batch as i64, s.in_h as i64, s.in_w as i64, s.cin as i64],
        (Kind::Float, Device::Cpu),
    );
    let out_addr = data_mut(&mut out)?.as_mut_ptr() as usize;
    let dy_row = s.out_w * s.cout;
    over_images(batch, threads(), |first, n| {
        // Zero once: each image overwrites only the interior.
        let mut padded = vec![0.0f32; g.in_len()];
        for i in first..first + n {
            for (oy, row) in grad[i * s.out_len()..][..s.out_len()]
                .chunks_exact(dy_row)
                .enumerate()
            {
                let at = ((oy + pad) * g.in_w + pad) * g.cin;
                padded[at..at + dy_row].copy_from_slice(row);
            }
            // SAFETY: each call writes the disjoint output image `i` of `out`, which
            // outlives the scoped threads; no other reference writes it.
            let out_img = unsafe {
                std::slice::from_raw_parts_mut(
                    (out_addr as *mut f32).add(i * s.in_len()),
                    s.in_len(),
                )
            };
            let then = match gate {
                Some(x) => Epilogue::Gate(&x[i * s.in_len()..][..s.in_len()]),
                None => Epilogue::None,
            };
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `available()` checked AVX2 and FMA; `padded` is one whole input image of
            // `g`, `out_img` (and the gate) one whole output of it; the weights are
            // `g.taps() × g.cout` and the bias `g.cout` long.
            unsafe {
                avx2::forward(
                    &g,
                    &padded,
                    &packed,
                    &zero_bias,
                    then,
                    out_img,
                    pad..pad + s.out_h,
                )
            }
        }
    });
    Ok(out)
}

/// The batch of a weight gradient's input `x` and output gradient `dy`, checked against `s`
/// (and its output channels a multiple of 16, as the kernels take them).
fn weight_grad_batch(s: &ConvShape, x: &Tensor, dy: &Tensor) -> Result<usize, NativeConvError> {
    let batch = batch_of(s, x)?;
    if dy.size() != [batch as i64, s.out_h as i64, s.out_w as i64, s.cout as i64]
        || !s.cout.is_multiple_of(16)
    {
        return Err(NativeConvError::Shape(format!(
            "output gradient {:?} for {s:?}",
            dy.size()
        )));
    }
    Ok(batch)
}

fn batch_of(s: &ConvShape, x: &Tensor) -> Result<usize, NativeConvError> {
    let size = x.size();
    match size.as_slice() {
        [b, h, w, c] if [*h, *w, *c] == [s.in_h as i64, s.in_w as i64, s.cin as i64] => {
            Ok(*b as usize)
        }
        _ => Err(NativeConvError::Shape(format!("input {size:?} for {s:?}"))),
    }
}

#[cfg(test)]
mod tests;
