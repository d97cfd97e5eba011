//! 2-D max and average pooling, reading planar or channels-last input through strides and
//! writing channels-last output (`[H][W][C]`).
//!
//! Pooling is a small share of any policy's work (one pass over its input), so this is a
//! plain loop; padding is handled by bounds, not by a padded copy, because max pooling pads
//! with −∞ and average pooling may leave the padding out of its divisor.

/// Which pooling.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PoolKind {
    /// The largest value in the window (padding never wins).
    Max,
    /// The mean of the window; `count_pad`: the divisor counts padded positions inside the
    /// padded image (ONNX `count_include_pad`), else only the input's.
    Average {
        /// Whether padding counts in the divisor.
        count_pad: bool,
    },
}

/// Shape of one pooling.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Pool {
    /// Max or average.
    pub kind: PoolKind,
    /// Channels.
    pub channels: usize,
    /// Input height and width (unpadded).
    pub in_hw: (usize, usize),
    /// Input strides in floats: (channel, row, column).
    pub in_strides: (usize, usize, usize),
    /// Kernel height and width.
    pub kernel: (usize, usize),
    /// Strides (y, x).
    pub stride: (usize, usize),
    /// Dilations (y, x).
    pub dilation: (usize, usize),
    /// Padding before the input: (top, left).
    pub pad_begin: (usize, usize),
    /// Padding after the input: (bottom, right).
    pub pad_end: (usize, usize),
    /// Output height and width.
    pub out_hw: (usize, usize),
}

impl Pool {
    /// Floats the output occupies.
    pub fn out_len(&self) -> usize {
        self.out_hw.0 * self.out_hw.1 * self.channels
    }

    /// Floats the input must hold.
    pub fn in_len(&self) -> usize {
        let (cs, ys, xs) = self.in_strides;
        let (h, w) = self.in_hw;
        if self.channels == 0 || h == 0 || w == 0 {
            return 0;
        }
        (self.channels - 1) * cs + (h - 1) * ys + (w - 1) * xs + 1
    }

    /// Input positions (along one axis) window `o` covers, as signed coordinates.
    fn taps(
        o: usize,
        stride: usize,
        dilation: usize,
        k: usize,
        pad: usize,
    ) -> impl Iterator<Item = isize> {
        let start = (o * stride) as isize - pad as isize;
        (0..k).map(move |i| start + (i * dilation) as isize)
    }

    /// Runs the pooling from `input` into `out` (`out_len()` floats, channels-last).
    pub fn run(&self, input: &[f32], out: &mut [f32]) {
        assert!(input.len() >= self.in_len(), "pool input too short");
        assert!(out.len() >= self.out_len(), "pool output too short");
        let (cs, ys, xs) = self.in_strides;
        let (h, w) = (self.in_hw.0 as isize, self.in_hw.1 as isize);
        // The padded image's extent, for average pooling's count_include_pad divisor.
        let (top, left) = (-(self.pad_begin.0 as isize), -(self.pad_begin.1 as isize));
        let (bottom, right) = (h + self.pad_end.0 as isize, w + self.pad_end.1 as isize);
        for oy in 0..self.out_hw.0 {
            for ox in 0..self.out_hw.1 {
                let dst = &mut out[(oy * self.out_hw.1 + ox) * self.channels..][..self.channels];
                for (ch, d) in dst.iter_mut().enumerate() {
                    let mut max = f32::NEG_INFINITY;
                    let mut sum = 0.0f32;
                    let (mut inside, mut in_padded) = (0usize, 0usize);
                    for y in Self::taps(
                        oy,
                        self.stride.0,
                        self.dilation.0,
                        self.kernel.0,
                        self.pad_begin.0,
                    ) {
                        for x in Self::taps(
                            ox,
                            self.stride.1,
                            self.dilation.1,
                            self.kernel.1,
                            self.pad_begin.1,
                        ) {
                            if y >= top && y < bottom && x >= left && x < right {
                                in_padded += 1;
                            }
                            if y < 0 || y >= h || x < 0 || x >= w {
                                continue;
                            }
                            let v = input[ch * cs + y as usize * ys + x as usize * xs];
                            inside += 1;
                            sum += v;
                            // NaN propagates, as in the ONNX reference (numpy's max).
                            if v > max || v.is_nan() {
                                max = v;
                            }
                        }
                    }
                    *d = match self.kind {
                        PoolKind::Max => max,
                        PoolKind::Average { count_pad } => {
                            let count = if count_pad { in_padded } else { inside };
                            sum / count.max(1) as f32
                        }
                    };
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn planar(c: usize, h: usize, w: usize) -> (Vec<f32>, (usize, usize, usize)) {
        let v = (0..c * h * w).map(|i| i as f32).collect();
        (v, (h * w, w, 1))
    }

    #[test]
    fn max_and_average_of_two_by_two_windows() {
        let (x, strides) = planar(1, 2, 4);
        let pool = |kind| Pool {
            kind,
            channels: 1,
            in_hw: (2, 4),
            in_strides: strides,
            kernel: (2, 2),
            stride: (2, 2),
            dilation: (1, 1),
            pad_begin: (0, 0),
            pad_end: (0, 0),
            out_hw: (1, 2),
        };
        let mut out = vec![0.0; 2];
        pool(PoolKind::Max).run(&x, &mut out);
        assert_eq!(out, [5.0, 7.0]);
        pool(PoolKind::Average { count_pad: false }).run(&x, &mut out);
        assert_eq!(
            out,
            [(0.0 + 1.0 + 4.0 + 5.0) / 4.0, (2.0 + 3.0 + 6.0 + 7.0) / 4.0]
        );
    }

    #[test]
    fn padding_never_wins_a_max_and_counts_only_when_asked() {
        let x = vec![-1.0f32; 4];
        let pool = |kind| Pool {
            kind,
            channels: 1,
            in_hw: (2, 2),
            in_strides: (4, 2, 1),
            kernel: (2, 2),
            stride: (1, 1),
            dilation: (1, 1),
            pad_begin: (1, 1),
            pad_end: (0, 0),
            out_hw: (2, 2),
        };
        let mut out = vec![0.0; 4];
        pool(PoolKind::Max).run(&x, &mut out);
        assert_eq!(out, [-1.0; 4]);
        pool(PoolKind::Average { count_pad: false }).run(&x, &mut out);
        assert_eq!(out, [-1.0; 4]);
        pool(PoolKind::Average { count_pad: true }).run(&x, &mut out);
        // The top-left window holds one input value and three padded zeros.
        assert_eq!(out, [-0.25, -0.5, -0.5, -1.0]);
    }
}
