//! DrQ's random-shift augmentation as an exact integer crop.
//!
//! DrQ-v2 pads each image by 4 pixels (replicate) and resamples it with `grid_sample` on a grid
//! shifted by an integer number of pixels in [0, 2·pad]; its grid puts every sample exactly on a
//! pixel centre, so the result is a crop of the padded image. Here that crop is written directly
//! from the unpadded frame with clamped indices (replicate padding = clamping), in the sampler
//! thread, on u8, while the stack is assembled: no padded copy, no interpolation.

/// Padding of DrQ-v2's `RandomShiftsAug`.
pub const PAD: usize = 4;

/// Number of distinct shifts per axis: 0..=2·pad.
pub const SHIFTS: usize = 2 * PAD + 1;

/// A per-sample shift in pixels, each in `0..=2·pad` (`pad` itself is no shift).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shift {
    /// Horizontal offset into the padded image (DrQ-v2's grid x).
    pub dx: usize,
    /// Vertical offset into the padded image (DrQ-v2's grid y).
    pub dy: usize,
}

impl Shift {
    /// The identity shift (the un-augmented image).
    pub const NONE: Shift = Shift { dx: PAD, dy: PAD };
}

/// Writes `src` (`channels × height × width`, row-major) shifted by `shift` into `dst` (same
/// shape): `dst[c][y][x] = padded[c][y + dy][x + dx]` where `padded` is `src` padded by
/// [`PAD`] with replicated edges. Both slices must have `channels·height·width` elements.
pub fn shift_into(
    src: &[u8],
    dst: &mut [u8],
    channels: usize,
    height: usize,
    width: usize,
    shift: Shift,
) {
    debug_assert_eq!(src.len(), channels * height * width);
    debug_assert_eq!(dst.len(), channels * height * width);
    // Source column of output column x is clamp(x + dx - PAD, 0, width - 1). Columns left of
    // `lo` replicate column 0, right of `hi` replicate column width-1, the middle is contiguous.
    let off = shift.dx as isize - PAD as isize;
    let lo = (-off).clamp(0, width as isize) as usize; // first output column with src >= 0
    let hi = (width as isize - off).clamp(0, width as isize) as usize; // first with src >= width
    for c in 0..channels {
        let plane = &src[c * height * width..(c + 1) * height * width];
        let out_plane = &mut dst[c * height * width..(c + 1) * height * width];
        for y in 0..height {
            let sy = (y as isize + shift.dy as isize - PAD as isize).clamp(0, height as isize - 1)
                as usize;
            let row = &plane[sy * width..(sy + 1) * width];
            let out = &mut out_plane[y * width..(y + 1) * width];
            out[..lo].fill(row[0]);
            if hi > lo {
                let start = (lo as isize + off) as usize;
                out[lo..hi].copy_from_slice(&row[start..start + (hi - lo)]);
            }
            out[hi.max(lo)..].fill(row[width - 1]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    /// Independent reference: build the replicate-padded image explicitly, then crop it.
    fn pad_then_crop(src: &[u8], c: usize, h: usize, w: usize, s: Shift) -> Vec<u8> {
        let (ph, pw) = (h + 2 * PAD, w + 2 * PAD);
        let mut padded = vec![0u8; c * ph * pw];
        for ch in 0..c {
            for y in 0..ph {
                for x in 0..pw {
                    let sy = y.saturating_sub(PAD).min(h - 1);
                    let sx = x.saturating_sub(PAD).min(w - 1);
                    padded[(ch * ph + y) * pw + x] = src[(ch * h + sy) * w + sx];
                }
            }
        }
        let mut out = vec![0u8; c * h * w];
        for ch in 0..c {
            for y in 0..h {
                for x in 0..w {
                    out[(ch * h + y) * w + x] = padded[(ch * ph + y + s.dy) * pw + x + s.dx];
                }
            }
        }
        out
    }

    #[test]
    fn every_shift_equals_a_crop_of_the_padded_image() {
        let (c, h, w) = (3, 84, 84);
        let mut rng = Rng::new(5);
        let src: Vec<u8> = (0..c * h * w).map(|_| rng.below(256) as u8).collect();
        let mut dst = vec![0u8; src.len()];
        for dy in 0..SHIFTS {
            for dx in 0..SHIFTS {
                let s = Shift { dx, dy };
                shift_into(&src, &mut dst, c, h, w, s);
                assert_eq!(dst, pad_then_crop(&src, c, h, w, s), "shift {s:?}");
            }
        }
    }

    #[test]
    fn no_shift_is_identity_and_small_images_work() {
        let mut rng = Rng::new(6);
        let src: Vec<u8> = (0..2 * 5 * 3).map(|_| rng.below(256) as u8).collect();
        let mut dst = vec![0u8; src.len()];
        shift_into(&src, &mut dst, 2, 5, 3, Shift::NONE);
        assert_eq!(dst, src);
        // Images narrower than the padding: every output column is a replicated edge.
        for dx in 0..SHIFTS {
            let s = Shift { dx, dy: 0 };
            shift_into(&src, &mut dst, 2, 5, 3, s);
            assert_eq!(dst, pad_then_crop(&src, 2, 5, 3, s), "shift {s:?}");
        }
    }
}

#[cfg(test)]
mod drqv2_equivalence {
    use super::*;
    use crate::rng::Rng;
    use tch::{Kind, Tensor};

    /// DrQ-v2's `RandomShiftsAug.forward` for one image and a given integer shift, with
    /// libtorch's `grid_sample` (bilinear, zeros padding, align_corners = False).
    fn drqv2_shift(img: &Tensor, s: Shift) -> Tensor {
        let (_, _, h, _) = img.size4().unwrap();
        let pad = PAD as i64;
        let padded = img.pad([pad, pad, pad, pad], "replicate", None);
        let size = h + 2 * pad;
        let eps = 1.0 / size as f64;
        let arange = Tensor::linspace(-1.0 + eps, 1.0 - eps, size, (Kind::Float, tch::Device::Cpu))
            .narrow(0, 0, h);
        let xs = arange.unsqueeze(0).repeat([h, 1]).unsqueeze(2); // varies along width
        let ys = xs.transpose(1, 0);
        let base = Tensor::cat(&[&xs, &ys], 2).unsqueeze(0); // [1, h, h, 2]
        let shift = Tensor::from_slice(&[s.dx as f32, s.dy as f32]).view([1, 1, 1, 2])
            * (2.0 / size as f64);
        Tensor::grid_sampler(&padded, &(base + shift), 0, 0, false)
    }

    #[test]
    fn integer_crop_equals_drqv2_grid_sample() {
        crate::test_threads();
        let (c, h, w) = (3usize, 84usize, 84usize);
        let mut rng = Rng::new(8);
        let src: Vec<u8> = (0..c * h * w).map(|_| rng.below(256) as u8).collect();
        let img = Tensor::from_slice(&src)
            .view([1, c as i64, h as i64, w as i64])
            .to_kind(Kind::Float);
        let mut dst = vec![0u8; src.len()];
        let mut worst = 0.0f64;
        for dy in 0..SHIFTS {
            for dx in 0..SHIFTS {
                let s = Shift { dx, dy };
                shift_into(&src, &mut dst, c, h, w, s);
                let ours = Tensor::from_slice(&dst).to_kind(Kind::Float).view_as(&img);
                let theirs = drqv2_shift(&img, s);
                worst = worst.max((ours - theirs).abs().max().double_value(&[]));
            }
        }
        // grid_sample lands on pixel centres up to f32 rounding of the grid (~1e-5 px), so it
        // differs from the exact crop by far less than one grey level.
        assert!(worst < 0.05, "largest difference {worst} grey levels");
    }
}
