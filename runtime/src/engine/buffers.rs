//! The preallocated, 64-byte aligned f32 buffers a program runs in.

/// A 64-byte aligned block of 16 floats: the unit buffers are allocated in, so every buffer
/// starts on a cache line (and a 512-bit vector).
#[derive(Clone, Copy)]
#[repr(C, align(64))]
struct Block([f32; 16]);

/// One aligned buffer of at least `len` floats.
#[derive(Clone)]
pub struct AlignedBuf {
    blocks: Vec<Block>,
    len: usize,
}

impl AlignedBuf {
    /// A zeroed buffer of `len` floats.
    pub fn zeroed(len: usize) -> Self {
        AlignedBuf {
            blocks: vec![Block([0.0; 16]); len.div_ceil(16)],
            len,
        }
    }

    /// The floats.
    pub fn as_slice(&self) -> &[f32] {
        // SAFETY: `Block` is `repr(C)` around `[f32; 16]`, so the blocks are `len.div_ceil(16)
        // * 16 >= len` contiguous, initialised floats.
        unsafe { std::slice::from_raw_parts(self.blocks.as_ptr().cast::<f32>(), self.len) }
    }

    /// The floats, mutably.
    pub fn as_mut_slice(&mut self) -> &mut [f32] {
        // SAFETY: as in `as_slice`, and `&mut self` makes the borrow unique.
        unsafe { std::slice::from_raw_parts_mut(self.blocks.as_mut_ptr().cast::<f32>(), self.len) }
    }
}

/// Index of a buffer in a [`Buffers`] set.
pub type BufId = usize;

/// The buffers of one running state.
#[derive(Clone)]
pub struct Buffers {
    bufs: Vec<AlignedBuf>,
}

impl Buffers {
    /// Allocates one zeroed buffer per size.
    pub fn new(sizes: &[usize]) -> Self {
        Buffers {
            bufs: sizes.iter().map(|&n| AlignedBuf::zeroed(n)).collect(),
        }
    }

    /// Buffer `id`.
    pub fn get(&self, id: BufId) -> &[f32] {
        self.bufs[id].as_slice()
    }

    /// Buffer `id`, mutably.
    pub fn get_mut(&mut self, id: BufId) -> &mut [f32] {
        self.bufs[id].as_mut_slice()
    }

    /// Buffer `src` for reading and `dst` for writing; `None` for `dst` when they are the same
    /// buffer (the step then works in place).
    pub fn src_dst(&mut self, src: BufId, dst: BufId) -> (&[f32], &mut [f32]) {
        assert_ne!(src, dst, "src_dst needs two different buffers");
        if src < dst {
            let (a, b) = self.bufs.split_at_mut(dst);
            (a[src].as_slice(), b[0].as_mut_slice())
        } else {
            let (a, b) = self.bufs.split_at_mut(src);
            (b[0].as_slice(), a[dst].as_mut_slice())
        }
    }

    /// Two inputs and one distinct output.
    pub fn two_src_dst(&mut self, a: BufId, b: BufId, dst: BufId) -> (&[f32], &[f32], &mut [f32]) {
        assert!(
            a != dst && b != dst,
            "two_src_dst needs an output distinct from its inputs"
        );
        let dst_ptr: *mut AlignedBuf = &mut self.bufs[dst];
        // SAFETY: `dst` differs from `a` and `b`, so the mutable borrow of buffer `dst` does
        // not overlap the shared borrows of buffers `a` and `b` (which may be the same one).
        let out = unsafe { (*dst_ptr).as_mut_slice() };
        (self.bufs[a].as_slice(), self.bufs[b].as_slice(), out)
    }
}

/// Hands out buffer ids during compilation, reusing a buffer once nothing live refers to it.
#[derive(Debug, Default)]
pub struct BufferPlanner {
    sizes: Vec<usize>,
    refs: Vec<usize>,
    free: Vec<BufId>,
}

impl BufferPlanner {
    /// A buffer of at least `len` floats with one reference: a free one if any (the
    /// smallest that fits, else the largest, grown), else a new one.
    pub fn take(&mut self, len: usize) -> BufId {
        let fit = self
            .free
            .iter()
            .enumerate()
            .filter(|(_, &b)| self.sizes[b] >= len)
            .min_by_key(|(_, &b)| self.sizes[b])
            .or_else(|| {
                self.free
                    .iter()
                    .enumerate()
                    .max_by_key(|(_, &b)| self.sizes[b])
            })
            .map(|(i, _)| i);
        let id = match fit {
            Some(i) => self.free.swap_remove(i),
            None => {
                self.sizes.push(0);
                self.refs.push(0);
                self.sizes.len() - 1
            }
        };
        self.sizes[id] = self.sizes[id].max(len);
        self.refs[id] = 1;
        id
    }

    /// One more live value refers to `id` (an alias, e.g. a reshape).
    pub fn retain(&mut self, id: BufId) {
        self.refs[id] += 1;
    }

    /// One live value fewer refers to `id`; at zero the buffer is free for reuse.
    pub fn release(&mut self, id: BufId) {
        self.refs[id] -= 1;
        if self.refs[id] == 0 {
            self.free.push(id);
        }
    }

    /// Live references to `id`.
    pub fn refs(&self, id: BufId) -> usize {
        self.refs[id]
    }

    /// Final buffer sizes.
    pub fn sizes(&self) -> Vec<usize> {
        self.sizes.clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn buffers_are_aligned_and_zeroed() {
        let b = Buffers::new(&[3, 17, 1000]);
        for id in 0..3 {
            assert_eq!(b.get(id).as_ptr() as usize % 64, 0);
            assert!(b.get(id).iter().all(|&x| x == 0.0));
        }
        assert_eq!(b.get(1).len(), 17);
    }

    #[test]
    fn planner_reuses_freed_buffers_and_grows_them() {
        let mut p = BufferPlanner::default();
        let a = p.take(100);
        let b = p.take(50);
        p.release(a);
        let c = p.take(80);
        assert_eq!(c, a, "reuses the freed buffer that fits");
        p.retain(b);
        p.release(b);
        assert_eq!(p.refs(b), 1, "still referenced by the alias");
        p.release(b);
        let d = p.take(500);
        assert_eq!(d, b, "grows a free buffer rather than adding one");
        assert_eq!(p.sizes(), vec![100, 500]);
    }

    #[test]
    fn src_dst_split_both_ways() {
        let mut b = Buffers::new(&[4, 4]);
        b.get_mut(0)[0] = 1.0;
        let (s, d) = b.src_dst(0, 1);
        d[0] = s[0] + 1.0;
        let (s, d) = b.src_dst(1, 0);
        d[1] = s[0] + 1.0;
        assert_eq!(b.get(0), &[1.0, 3.0, 0.0, 0.0]);
    }
}
