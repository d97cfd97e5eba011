//! The process allocator, tuned for the learner's working set.
//!
//! One pixel update allocates and frees dozens of tensors of 10–60 MB (conv activations and
//! their gradients at batch 256). glibc serves every allocation above its mmap threshold (at
//! most 32 MB by default) with a fresh `mmap` and returns it with `munmap`, and trims the heap
//! top when more than 128 KB is free, so every update touches ~1 GB of new pages: millions of
//! page faults, each zeroing a page in the kernel. Measured by `trainer-lab profile-update` on a
//! 2-core VM: 3.4 M minor faults in a 37 s profile and the whole update 1.9× slower than with
//! the memory kept (trainer/README, "Where the update's time goes"). PyTorch's CPU tuning guides
//! make the same point with jemalloc or tcmalloc; glibc does it with two settings.

/// Allocations below this come from the heap (and are reused) instead of their own mapping.
const MMAP_THRESHOLD: i32 = 1 << 30;
/// Free memory at the heap top is returned to the system only above this.
const TRIM_THRESHOLD: i32 = i32::MAX;

/// The variable that turns the tuning off (`0`), e.g. to compare or to give memory back.
pub const KEEP_FREED_MEMORY_VAR: &str = "D3RQ_KEEP_FREED_MEMORY";

/// Makes glibc keep freed memory for reuse (unless `D3RQ_KEEP_FREED_MEMORY=0`). Call it first
/// thing in `main`, before large allocations. Returns whether the settings are in effect.
pub fn keep_freed_memory() -> bool {
    if std::env::var(KEEP_FREED_MEMORY_VAR).is_ok_and(|v| v == "0") {
        return false;
    }
    // SAFETY: mallopt only changes glibc's allocation parameters; it is safe to call at any
    // time from any thread and returns 0 for a value it refuses.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, MMAP_THRESHOLD) == 1
            && libc::mallopt(libc::M_TRIM_THRESHOLD, TRIM_THRESHOLD) == 1
    }
}
