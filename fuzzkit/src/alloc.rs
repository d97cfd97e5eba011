//! A global allocator that bounds single allocations and records the heap's peak.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

/// The system allocator with a cap on any one allocation and a live/peak byte count.
///
/// Install it in a fuzz test binary:
/// `#[global_allocator] static ALLOC: CappedAlloc = CappedAlloc::new(1 << 30);`
/// An allocation above the cap returns null, which Rust turns into an abort naming the size:
/// a parser that trusts a declared length is found in milliseconds instead of by the
/// machine running out of memory. Memory allocated by C libraries (MuJoCo, libtorch) does
/// not pass through it.
pub struct CappedAlloc {
    cap: usize,
    live: AtomicUsize,
    peak: AtomicUsize,
}

impl CappedAlloc {
    /// An allocator refusing single allocations larger than `cap` bytes.
    pub const fn new(cap: usize) -> Self {
        CappedAlloc {
            cap,
            live: AtomicUsize::new(0),
            peak: AtomicUsize::new(0),
        }
    }

    /// Bytes allocated and not yet freed.
    pub fn live(&self) -> usize {
        self.live.load(Ordering::Relaxed)
    }

    /// The most bytes live at once since the last [`reset_peak`](Self::reset_peak).
    pub fn peak(&self) -> usize {
        self.peak.load(Ordering::Relaxed)
    }

    /// Starts a new peak from what is live now.
    pub fn reset_peak(&self) {
        self.peak.store(self.live(), Ordering::Relaxed);
    }

    /// The cap on one allocation.
    pub fn cap(&self) -> usize {
        self.cap
    }

    fn grew(&self, by: usize) {
        let now = self.live.fetch_add(by, Ordering::Relaxed) + by;
        self.peak.fetch_max(now, Ordering::Relaxed);
    }
}

// SAFETY: every call forwards to `System` with the caller's layout unchanged, or returns null
// (allowed by GlobalAlloc's contract); the counters are atomics and never touch memory.
unsafe impl GlobalAlloc for CappedAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if layout.size() > self.cap {
            return std::ptr::null_mut();
        }
        // SAFETY: same layout, same contract as our caller's.
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            self.grew(layout.size());
        }
        p
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        if layout.size() > self.cap {
            return std::ptr::null_mut();
        }
        // SAFETY: same layout, same contract as our caller's.
        let p = unsafe { System.alloc_zeroed(layout) };
        if !p.is_null() {
            self.grew(layout.size());
        }
        p
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from this allocator (i.e. from System) with this layout.
        unsafe { System.dealloc(ptr, layout) };
        self.live.fetch_sub(layout.size(), Ordering::Relaxed);
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if new_size > self.cap {
            return std::ptr::null_mut();
        }
        // SAFETY: `ptr`/`layout` came from this allocator; same contract as our caller's.
        let p = unsafe { System.realloc(ptr, layout, new_size) };
        if !p.is_null() {
            self.live.fetch_sub(layout.size(), Ordering::Relaxed);
            self.grew(new_size);
        }
        p
    }
}
