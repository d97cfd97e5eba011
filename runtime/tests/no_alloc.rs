//! `Policy::act` allocates nothing on the native engine: a counting global allocator (this
//! test binary's own) sees no allocation during many calls, on the uint8 and float models,
//! nor in the call that takes a new version from its updater, and sees the ones tract makes,
//! so the counter is known to work.

mod common;

use runtime::{EngineChoice, LoadOptions, Policy};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

struct Counting;

static COUNTING: AtomicBool = AtomicBool::new(false);
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards to the system allocator; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations made by `f` (this test binary runs its tests one at a time: see `main`).
fn allocations_during(f: impl FnOnce()) -> usize {
    ALLOCATIONS.store(0, Ordering::SeqCst);
    COUNTING.store(true, Ordering::SeqCst);
    f();
    COUNTING.store(false, Ordering::SeqCst);
    ALLOCATIONS.load(Ordering::SeqCst)
}

// One test function so no other test thread allocates while counting.
#[test]
fn act_allocates_nothing_on_the_native_engine() {
    for r in common::references() {
        let mut policy = Policy::load(&r.model).unwrap();
        assert_eq!(policy.info().engine, runtime::EngineKind::Native);
        let floats: Vec<f32> = r.obs(0).iter().map(|&b| f32::from(b)).collect();
        policy.act(r.obs(0)).unwrap(); // first call outside the count, like a warm-up
        let n = allocations_during(|| {
            for i in 0..50 {
                let a = policy.act(r.obs(i % r.obs_count)).unwrap();
                std::hint::black_box(a);
                if !r.input_is_u8 {
                    std::hint::black_box(policy.act(&floats).unwrap());
                }
            }
        });
        assert_eq!(
            n,
            0,
            "{}: {n} allocations in 50 act() calls",
            r.model.display()
        );

        // Nor an action that takes a new version (compiled and offered off the count, as a
        // loader thread would), nor the ones after it.
        let updater = policy.updater();
        updater.offer(Policy::load(&r.model).unwrap(), 1).unwrap();
        let n = allocations_during(|| {
            for i in 0..10 {
                std::hint::black_box(policy.act(r.obs(i % r.obs_count)).unwrap());
            }
        });
        assert_eq!(policy.version(), 1);
        assert_eq!(
            n,
            0,
            "{}: {n} allocations in the action that swapped versions and the 9 after",
            r.model.display()
        );
        updater.collect();

        // Refusals allocate only their error message, and do not disturb later calls.
        let short = vec![0u8; 10];
        assert!(policy.act(&short).is_err());
        assert!(policy.act(r.obs(0)).is_ok());

        // Nor with bf16 dense weights.
        let opts = LoadOptions {
            dense_weights: runtime::WeightPrecision::Bf16,
            ..LoadOptions::default()
        };
        let mut bf16 = Policy::load_with(&r.model, &opts).unwrap();
        bf16.act(r.obs(0)).unwrap();
        let n = allocations_during(|| {
            for i in 0..10 {
                std::hint::black_box(bf16.act(r.obs(i % r.obs_count)).unwrap());
            }
        });
        assert_eq!(
            n,
            0,
            "{}: {n} allocations with bf16 weights",
            r.model.display()
        );

        // The counter works: tract's engine allocates its tensors on every call.
        let opts = LoadOptions {
            engine: EngineChoice::Tract,
            ..LoadOptions::default()
        };
        let mut tract = Policy::load_with(&r.model, &opts).unwrap();
        tract.act(r.obs(0)).unwrap();
        let n = allocations_during(|| {
            tract.act(r.obs(1)).unwrap();
        });
        assert!(n > 0, "the counting allocator saw no allocation from tract");
    }
}
