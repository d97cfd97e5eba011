//! Several threads on one observation (opt-in latency mode): the convolutions are split by
//! output rows and the large dense layers by output rows, the other steps run on the calling
//! thread.
//!
//! With a batch of one, the dense layers are bound by how fast their weights stream from
//! memory and the convolutions by one core's multiply-adds; a second core adds both. The split
//! gives the same bits as one thread: convolution rows are independent, and dense chunks start
//! at multiples of the kernels' four-row blocks ([`PackedDense::run_rows`]).
//!
//! Why not a general pool (rayon was tried): a step takes 0.1–0.4 ms, and a pool's idle
//! workers go to sleep within microseconds, so every split step paid a wake-up (tens to
//! hundreds of µs on a VM) and two threads were often slower than one. Here the calling thread
//! works too, chunks are claimed one at a time from a shared counter (a thread the OS delays
//! leaves its share to the others; a helper still asleep costs nothing but its share), and
//! helpers spin for [`SPIN`] after their last chunk before they park, as onnxruntime's
//! intra-op threads do.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicBool, AtomicPtr, AtomicU32, AtomicU64, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use super::kernels;
use super::kernels::conv::PackedConv;
use super::kernels::dense::PackedDense;

/// How long a helper spins for the next chunk after its last one before it parks: longer than
/// the gaps between the steps of one observation, shorter than a control period's idle time
/// is worth burning.
const SPIN: Duration = Duration::from_millis(1);

/// Dense layers with fewer multiply-adds than this run on the calling thread alone: splitting
/// them costs more than it saves (the policy head, 1024 → 6).
const MIN_SPLIT_DENSE: usize = 1 << 16;

/// One parallel step: a function of the chunk index. Lives on the caller's stack while the
/// step runs.
struct Job<'a> {
    run: &'a (dyn Fn(usize) + Sync),
}

/// The claim word: `epoch << 32 | chunks << 16 | next`. A chunk is claimed by a
/// compare-exchange that also checks the epoch, so a helper that saw an old step never takes
/// a chunk of a new one; the chunk count travels in the word, so nobody reads the job to
/// learn it.
fn pack(epoch: u64, chunks: u64, next: u64) -> u64 {
    (epoch << 32) | (chunks << 16) | next
}

fn unpack(word: u64) -> (u64, u64, u64) {
    (word >> 32, (word >> 16) & 0xFFFF, word & 0xFFFF)
}

/// Most chunks one step may have (the claim word's 16 bits).
const MAX_CHUNKS: usize = 0xFFFF;

struct Shared {
    claim: AtomicU64,
    /// The current step's job (valid while a chunk of its epoch is claimed and not done).
    job: AtomicPtr<Job<'static>>,
    done: AtomicU32,
    /// A helper's chunk panicked.
    panicked: AtomicBool,
    stop: AtomicBool,
    /// Per helper: it is parked, or about to, and must be unparked for new work.
    sleeping: Vec<AtomicBool>,
}

impl Shared {
    /// Claims and runs chunks of the step with `epoch` until none is left.
    fn work(&self, epoch: u64) {
        let mut word = self.claim.load(Ordering::Acquire);
        loop {
            let (e, chunks, next) = unpack(word);
            if e != epoch || next >= chunks {
                return;
            }
            match self.claim.compare_exchange_weak(
                word,
                word + 1,
                Ordering::AcqRel,
                Ordering::Acquire,
            ) {
                Ok(_) => {
                    // SAFETY: the chunk was claimed at `epoch`, and the caller of `Team::chunks`
                    // keeps that step's job alive until every claimed chunk is counted done
                    // (below); the pointer was stored before the release that published the
                    // epoch this claim read.
                    let job = unsafe { &*self.job.load(Ordering::Acquire) };
                    if catch_unwind(AssertUnwindSafe(|| (job.run)(next as usize))).is_err() {
                        self.panicked.store(true, Ordering::Relaxed);
                    }
                    self.done.fetch_add(1, Ordering::Release);
                    word = self.claim.load(Ordering::Acquire);
                }
                Err(now) => word = now,
            }
        }
    }
}

/// The threads that compute one observation together: the calling thread and `threads − 1`
/// helpers.
pub struct Team {
    shared: Arc<Shared>,
    helpers: Vec<JoinHandle<()>>,
    /// The last step's epoch.
    epoch: AtomicU64,
}

impl std::fmt::Debug for Team {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Team")
            .field("threads", &self.threads())
            .finish()
    }
}

impl Team {
    /// A team of `threads` threads (at least 2) counting the caller's; each helper first runs
    /// `on_start` (e.g. to take the control loop's scheduling).
    pub fn new(
        threads: usize,
        on_start: impl Fn() + Send + Sync + 'static,
    ) -> Result<Team, String> {
        if threads < 2 {
            return Err(format!("a team needs at least 2 threads, not {threads}"));
        }
        let shared = Arc::new(Shared {
            claim: AtomicU64::new(0),
            job: AtomicPtr::new(std::ptr::null_mut()),
            done: AtomicU32::new(0),
            panicked: AtomicBool::new(false),
            stop: AtomicBool::new(false),
            sleeping: (1..threads).map(|_| AtomicBool::new(false)).collect(),
        });
        let on_start = Arc::new(on_start);
        let mut team = Team {
            shared: Arc::clone(&shared),
            helpers: Vec::new(),
            epoch: AtomicU64::new(0),
        };
        for index in 0..threads - 1 {
            let shared = Arc::clone(&shared);
            let on_start = Arc::clone(&on_start);
            let handle = std::thread::Builder::new()
                .name(format!("d3rq-team-{}", index + 1))
                .spawn(move || {
                    on_start();
                    helper(&shared, index);
                })
                .map_err(|e| format!("cannot start a helper thread: {e}"))?;
            team.helpers.push(handle);
        }
        Ok(team)
    }

    /// Threads in the team, the caller's included.
    pub fn threads(&self) -> usize {
        self.helpers.len() + 1
    }

    /// Runs `run(i)` for every chunk `i` in `0..chunks`, each exactly once, on the team; returns
    /// when all are done.
    fn chunks(&self, chunks: usize, run: &(dyn Fn(usize) + Sync)) {
        assert!(chunks <= MAX_CHUNKS, "{chunks} chunks in one step");
        let epoch = (self.epoch.load(Ordering::Relaxed) + 1) & 0xFFFF_FFFF;
        self.epoch.store(epoch, Ordering::Relaxed);
        let job = Job { run };
        let shared = &*self.shared;
        // Every chunk of the previous step is done (waited for below), so no helper reads the
        // job pointer or counts a chunk until the new epoch is published.
        shared.done.store(0, Ordering::Relaxed);
        shared.job.store(
            (&job as *const Job<'_>).cast_mut().cast(),
            Ordering::Relaxed,
        );
        shared
            .claim
            .store(pack(epoch, chunks as u64, 0), Ordering::SeqCst);
        for (i, sleeping) in shared.sleeping.iter().enumerate() {
            if sleeping.swap(false, Ordering::SeqCst) {
                self.helpers[i].thread().unpark();
            }
        }
        shared.work(epoch);
        while shared.done.load(Ordering::Acquire) < chunks as u32 {
            std::hint::spin_loop();
        }
        if shared.panicked.swap(false, Ordering::Relaxed) {
            panic!("a thread of the team panicked computing its part of a step");
        }
    }

    /// The convolution, its output rows shared out.
    pub(crate) fn conv(&self, conv: &PackedConv, input: &[f32], out: &mut [f32]) {
        let isa = kernels::isa();
        let rows = conv.geom.out_hw.0;
        let row = conv.row_len();
        // A few chunks per thread, so one the OS delays is made up by the others.
        let per_chunk = (rows / (4 * self.threads())).max(1);
        let out = &mut out[..rows * row];
        let base = SharedOut(out.as_mut_ptr());
        self.chunks(rows.div_ceil(per_chunk), &|i| {
            let first = i * per_chunk;
            let last = (first + per_chunk).min(rows);
            // SAFETY: chunk `i` is run once, its rows `first..last` are this chunk's alone,
            // and they lie inside `out`, which the caller borrows mutably until every chunk
            // is done.
            let chunk = unsafe { base.slice(first * row, (last - first) * row) };
            conv.run_rows(isa, input, chunk, first..last);
        });
    }

    /// The dense layer, its outputs shared out when it is large.
    pub(crate) fn dense(&self, dense: &PackedDense, x: &[f32], out: &mut [f32]) {
        if dense.n * dense.k < MIN_SPLIT_DENSE || dense.n < 8 {
            dense.run(x, out);
            return;
        }
        let isa = kernels::isa();
        // Multiples of 4 rows: the kernels' blocks, so the bits equal one thread's.
        let per_chunk = (dense.n / (4 * self.threads()) / 4 * 4).max(4);
        let n = dense.n;
        let base = SharedOut(out[..n].as_mut_ptr());
        self.chunks(n.div_ceil(per_chunk), &|i| {
            let first = i * per_chunk;
            let last = (first + per_chunk).min(n);
            // SAFETY: as for the convolution: disjoint rows, each chunk once, inside `out`.
            let chunk = unsafe { base.slice(first, last - first) };
            dense.run_rows(isa, x, chunk, first..last);
        });
    }
}

impl Drop for Team {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::SeqCst);
        for h in &self.helpers {
            h.thread().unpark();
        }
        for h in self.helpers.drain(..) {
            let _ = h.join();
        }
    }
}

/// A helper's life: wait for a step of a new epoch, spinning up to [`SPIN`] since its last
/// work, then parked; take chunks of it; again.
fn helper(shared: &Shared, index: usize) {
    let mut seen = 0u64;
    let mut last_work = Instant::now();
    while !shared.stop.load(Ordering::Relaxed) {
        let (epoch, chunks, next) = unpack(shared.claim.load(Ordering::Acquire));
        if epoch != seen && next < chunks {
            shared.work(epoch);
            seen = epoch;
            last_work = Instant::now();
            continue;
        }
        if last_work.elapsed() < SPIN {
            std::hint::spin_loop();
            continue;
        }
        // Announce the sleep, then look once more: a step published in between either sees
        // the flag (and unparks) or is seen here.
        shared.sleeping[index].store(true, Ordering::SeqCst);
        let (epoch, chunks, next) = unpack(shared.claim.load(Ordering::SeqCst));
        if (epoch != seen && next < chunks) || shared.stop.load(Ordering::SeqCst) {
            shared.sleeping[index].store(false, Ordering::SeqCst);
            continue;
        }
        std::thread::park();
        shared.sleeping[index].store(false, Ordering::SeqCst);
        last_work = Instant::now();
    }
}

/// The output buffer of a split step, shared by the chunks (each writes only its own range).
#[derive(Clone, Copy)]
struct SharedOut(*mut f32);

// SAFETY: the pointer is only turned into disjoint slices, one per chunk (see `slice`).
unsafe impl Sync for SharedOut {}

impl SharedOut {
    /// `len` floats from `start`.
    ///
    /// # Safety
    /// The range lies inside the buffer, no other live slice overlaps it, and the buffer
    /// outlives the slice.
    unsafe fn slice<'a>(self, start: usize, len: usize) -> &'a mut [f32] {
        // SAFETY: the caller's contract.
        unsafe { std::slice::from_raw_parts_mut(self.0.add(start), len) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::AtomicUsize;

    #[test]
    fn every_chunk_runs_exactly_once_step_after_step() {
        let team = Team::new(3, || {}).unwrap();
        for step in 0..2000 {
            let chunks = 1 + step % 40;
            let counts: Vec<AtomicUsize> = (0..chunks).map(|_| AtomicUsize::new(0)).collect();
            team.chunks(chunks, &|i| {
                counts[i].fetch_add(1, Ordering::Relaxed);
            });
            assert!(
                counts.iter().all(|c| c.load(Ordering::Relaxed) == 1),
                "step {step}"
            );
            if step % 500 == 0 {
                // Long enough for the helpers to park: they must wake for the next step.
                std::thread::sleep(SPIN * 3);
            }
        }
    }

    #[test]
    fn a_panicking_chunk_is_reported_and_the_team_goes_on() {
        let team = Team::new(2, || {}).unwrap();
        let r = catch_unwind(AssertUnwindSafe(|| {
            team.chunks(64, &|i| assert!(i != 63, "chunk 63"));
        }));
        assert!(r.is_err());
        let n = AtomicUsize::new(0);
        team.chunks(10, &|_| {
            n.fetch_add(1, Ordering::Relaxed);
        });
        assert_eq!(n.load(Ordering::Relaxed), 10);
    }
}
