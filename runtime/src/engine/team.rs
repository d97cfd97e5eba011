//! Several threads on one observation (opt-in latency mode): the convolutions are split by
//! output rows and the large dense layers by output rows, the other steps run on one thread.
//!
//! With a batch of one, the dense layers are bound by how fast their weights stream from
//! memory and the convolutions by one core's multiply-adds; a second core adds both. The split
//! gives the same bits as one thread: convolution rows are independent, and dense chunks start
//! at multiples of the kernels' four-row blocks ([`PackedDense::run_rows`]). The team is a
//! rayon pool (work stealing, so a thread the OS delays leaves its chunks to the others); the
//! calling thread hands the whole observation to it and waits.

use rayon::prelude::*;

use super::kernels::conv::PackedConv;
use super::kernels::dense::PackedDense;
use super::kernels::Isa;

/// Dense layers with fewer multiply-adds than this run on one thread: splitting them costs
/// more than it saves (the policy head, 1024 → 6).
const MIN_SPLIT_DENSE: usize = 1 << 16;

/// The threads that compute one observation together.
pub struct Team {
    pool: rayon::ThreadPool,
    threads: usize,
}

impl std::fmt::Debug for Team {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Team")
            .field("threads", &self.threads)
            .finish()
    }
}

impl Team {
    /// A team of `threads` threads (at least 2), each starting with `on_start` (e.g. the
    /// control loop's scheduling settings).
    pub fn new(
        threads: usize,
        on_start: impl Fn(usize) + Send + Sync + 'static,
    ) -> Result<Team, String> {
        if threads < 2 {
            return Err(format!("a team needs at least 2 threads, not {threads}"));
        }
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .thread_name(|i| format!("d3rq-team-{i}"))
            .start_handler(on_start)
            .build()
            .map_err(|e| format!("cannot start {threads} threads: {e}"))?;
        Ok(Team { pool, threads })
    }

    /// Threads in the team.
    pub fn threads(&self) -> usize {
        self.threads
    }

    /// Runs `f` on the team (the caller waits); the splits inside use its threads.
    pub(crate) fn run<R: Send>(&self, f: impl FnOnce() -> R + Send) -> R {
        self.pool.install(f)
    }

    /// The convolution, its output rows shared out (call inside [`Team::run`]).
    pub(crate) fn conv(&self, conv: &PackedConv, isa: Isa, input: &[f32], out: &mut [f32]) {
        let rows = conv.geom.out_hw.0;
        let row = conv.row_len();
        // A few chunks per thread, so one the OS delays is made up by the others.
        let per_chunk = (rows / (4 * self.threads)).max(1);
        out[..rows * row]
            .par_chunks_mut(per_chunk * row)
            .enumerate()
            .for_each(|(i, chunk)| {
                let first = i * per_chunk;
                conv.run_rows(isa, input, chunk, first..(first + per_chunk).min(rows));
            });
    }

    /// The dense layer, its outputs shared out when it is large (call inside [`Team::run`]).
    pub(crate) fn dense(&self, dense: &PackedDense, isa: Isa, x: &[f32], out: &mut [f32]) {
        if dense.n * dense.k < MIN_SPLIT_DENSE || dense.n < 8 {
            dense.run_on(isa, x, out);
            return;
        }
        // Multiples of 4 rows: the kernels' blocks, so the bits equal one thread's.
        let per_chunk = (dense.n / (4 * self.threads) / 4 * 4).max(4);
        out[..dense.n]
            .par_chunks_mut(per_chunk)
            .enumerate()
            .for_each(|(i, chunk)| {
                let first = i * per_chunk;
                dense.run_rows(isa, x, chunk, first..first + chunk.len());
            });
    }
}
