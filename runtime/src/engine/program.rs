//! A compiled program: a fixed list of steps over preallocated buffers.

use super::buffers::{BufId, Buffers};
use super::kernels::conv::PackedConv;
use super::kernels::dense::PackedDense;
use super::kernels::elementwise::{self as ew, Binary, ConstOperand, Grid, Unary};
use super::kernels::pool::Pool;
use super::team::Team;

/// One step of a program. Every step reads and writes buffers of fixed size; none allocates.
#[derive(Debug, Clone)]
pub enum Step {
    /// `dst[i] = lut[input[i]]`: a uint8 input through a chain of element-wise operations,
    /// evaluated once per byte value at compile time.
    Lut {
        /// Output buffer.
        dst: BufId,
        /// The 256 results.
        lut: Box<[f32; 256]>,
    },
    /// `dst = op(src)` over a grid.
    Unary {
        /// Input.
        src: BufId,
        /// Output (may equal `src`).
        dst: BufId,
        /// Region.
        grid: Grid,
        /// Operation.
        op: Unary,
    },
    /// `dst = op(src, k)`, in place when `src == dst`.
    BinaryConst {
        /// Input.
        src: BufId,
        /// Output (may equal `src`).
        dst: BufId,
        /// Region.
        grid: Grid,
        /// Operation.
        op: Binary,
        /// Constant operand.
        k: ConstOperand,
        /// Whether the constant is the left operand.
        const_left: bool,
    },
    /// `dst = op(a, b)`, contiguous, same length.
    Binary {
        /// Left input.
        a: BufId,
        /// Right input.
        b: BufId,
        /// Output (distinct from both inputs).
        dst: BufId,
        /// Elements.
        len: usize,
        /// Operation.
        op: Binary,
    },
    /// Zero-padded channels-last copy of a planar or channels-last image.
    Pad {
        /// Input.
        src: BufId,
        /// Output, `(h + top + bottom)·(w + left + right)·c` floats.
        dst: BufId,
        /// Channels, height, width of the input.
        chw: (usize, usize, usize),
        /// Input strides (channel, row, column).
        strides: (usize, usize, usize),
        /// Top and left padding.
        top_left: (usize, usize),
        /// Padded width.
        padded_w: usize,
        /// Output length.
        len: usize,
    },
    /// Convolution.
    Conv {
        /// Input.
        src: BufId,
        /// Output (channels-last).
        dst: BufId,
        /// Weights and shape.
        conv: Box<PackedConv>,
    },
    /// Dense layer.
    Dense {
        /// Input.
        src: BufId,
        /// Output.
        dst: BufId,
        /// Weights and shape.
        dense: Box<PackedDense>,
    },
    /// Max or average pooling (channels-last output).
    Pool {
        /// Input.
        src: BufId,
        /// Output (distinct from `src`).
        dst: BufId,
        /// Kind and shape.
        pool: Box<Pool>,
    },
    /// Layer normalisation over contiguous rows.
    LayerNorm {
        /// Input.
        src: BufId,
        /// Output (distinct from `src`).
        dst: BufId,
        /// Rows.
        rows: usize,
        /// Values per row.
        cols: usize,
        /// Epsilon.
        eps: f32,
        /// Scale.
        gamma: Option<Vec<f32>>,
        /// Shift.
        beta: Option<Vec<f32>>,
    },
    /// Channels-last `[h·w][cs]` to planar `[c][h·w]`.
    ToPlanar {
        /// Input.
        src: BufId,
        /// Output.
        dst: BufId,
        /// Channels.
        c: usize,
        /// Channel stride of the input.
        cs: usize,
        /// Pixels.
        pixels: usize,
    },
}

/// Where the observation enters the program.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InputSlot {
    /// Raw bytes, read only by [`Step::Lut`].
    U8,
    /// Floats written into this buffer before the run.
    F32(BufId),
}

/// A compiled model for a batch of one.
#[derive(Debug, Clone)]
pub struct Program {
    /// Steps in execution order.
    pub steps: Vec<Step>,
    /// Size of each buffer in floats.
    pub buffer_sizes: Vec<usize>,
    /// The input.
    pub input: InputSlot,
    /// Elements in the input.
    pub input_len: usize,
    /// Buffer and length of the output.
    pub output: (BufId, usize),
    /// One line per step, for profiles.
    pub labels: Vec<String>,
}

impl Program {
    /// Fresh buffers for one running state.
    pub fn buffers(&self) -> Buffers {
        Buffers::new(&self.buffer_sizes)
    }

    /// Stores every dense layer's weights as bfloat16
    /// ([`PackedDense::round_weights_to_bf16`]): half the bytes per call, the arithmetic
    /// still f32. Returns how many layers changed.
    pub fn round_dense_weights_to_bf16(&mut self) -> usize {
        let mut changed = 0;
        for (step, label) in self.steps.iter_mut().zip(&mut self.labels) {
            if let Step::Dense { dense, .. } = step {
                if !dense.is_bf16() {
                    dense.round_weights_to_bf16();
                    label.push_str(" (bf16 weights)");
                    changed += 1;
                }
            }
        }
        changed
    }

    /// Runs every step; `bytes` is the observation for a uint8 program (ignored otherwise:
    /// a float program's input was written to its buffer by the caller). Returns the output.
    pub fn run<'b>(&self, bufs: &'b mut Buffers, bytes: &[u8]) -> &'b [f32] {
        for step in &self.steps {
            run_step(step, bufs, bytes, None);
        }
        &bufs.get(self.output.0)[..self.output.1]
    }

    /// [`Program::run`] on a team of threads: convolutions and large dense layers shared out,
    /// the same bits as one thread.
    pub fn run_team<'b>(&self, bufs: &'b mut Buffers, bytes: &[u8], team: &Team) -> &'b [f32] {
        for step in &self.steps {
            run_step(step, bufs, bytes, Some(team));
        }
        &bufs.get(self.output.0)[..self.output.1]
    }

    /// Runs the steps one by one, calling `each(index)` after each (for per-step timing).
    pub fn run_observed(&self, bufs: &mut Buffers, bytes: &[u8], mut each: impl FnMut(usize)) {
        for (i, step) in self.steps.iter().enumerate() {
            run_step(step, bufs, bytes, None);
            each(i);
        }
    }
}

/// Runs one step; with a `team`, convolutions and dense layers are shared out on it.
fn run_step(step: &Step, bufs: &mut Buffers, bytes: &[u8], team: Option<&Team>) {
    match step {
        Step::Lut { dst, lut } => {
            let d = bufs.get_mut(*dst);
            for (d, &b) in d.iter_mut().zip(bytes) {
                *d = lut[b as usize];
            }
        }
        Step::Unary { src, dst, grid, op } => {
            if src == dst {
                ew::unary_in_place(*op, *grid, bufs.get_mut(*dst));
            } else {
                let (s, d) = bufs.src_dst(*src, *dst);
                ew::unary(*op, *grid, s, d);
            }
        }
        Step::BinaryConst {
            src,
            dst,
            grid,
            op,
            k,
            const_left,
        } => {
            if src == dst {
                ew::binary_const_in_place(*op, k, *const_left, *grid, bufs.get_mut(*dst));
            } else {
                let (s, d) = bufs.src_dst(*src, *dst);
                ew::binary_const(*op, k, *const_left, *grid, s, d);
            }
        }
        Step::Binary { a, b, dst, len, op } => {
            let (a, b, d) = bufs.two_src_dst(*a, *b, *dst);
            ew::binary(*op, &a[..*len], &b[..*len], &mut d[..*len]);
        }
        Step::Pad {
            src,
            dst,
            chw,
            strides,
            top_left,
            padded_w,
            len,
        } => {
            let (s, d) = bufs.src_dst(*src, *dst);
            let d = &mut d[..*len];
            d.fill(0.0);
            let (c, h, w) = *chw;
            let (cs, ys, xs) = *strides;
            for y in 0..h {
                for x in 0..w {
                    let o = ((y + top_left.0) * padded_w + x + top_left.1) * c;
                    for ch in 0..c {
                        d[o + ch] = s[ch * cs + y * ys + x * xs];
                    }
                }
            }
        }
        Step::Conv { src, dst, conv } => {
            let (s, d) = bufs.src_dst(*src, *dst);
            match team {
                Some(team) => team.conv(conv, s, d),
                None => conv.run(s, d),
            }
        }
        Step::Dense { src, dst, dense } => {
            let (s, d) = bufs.src_dst(*src, *dst);
            match team {
                Some(team) => team.dense(dense, s, d),
                None => dense.run(s, d),
            }
        }
        Step::Pool { src, dst, pool } => {
            let (s, d) = bufs.src_dst(*src, *dst);
            pool.run(s, d);
        }
        Step::LayerNorm {
            src,
            dst,
            rows,
            cols,
            eps,
            gamma,
            beta,
        } => {
            let (s, d) = bufs.src_dst(*src, *dst);
            ew::layer_norm(*rows, *cols, *eps, gamma.as_deref(), beta.as_deref(), s, d);
        }
        Step::ToPlanar {
            src,
            dst,
            c,
            cs,
            pixels,
        } => {
            let (s, d) = bufs.src_dst(*src, *dst);
            for px in 0..*pixels {
                for ch in 0..*c {
                    d[ch * pixels + px] = s[px * cs + ch];
                }
            }
        }
    }
}
