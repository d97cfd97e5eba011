//! Seeded mutation fuzzing for d3rq's tests.
//!
//! Every input that reaches d3rq from outside (MJCF, ONNX, checkpoint and replay files, the
//! worker and broker wires, the C ABI) has a fuzz test built from three parts:
//!
//! * [`Mutator`]: byte-level mutations (truncate, flip, interesting integers and floats,
//!   delete, duplicate, insert, splice two inputs) that a target's own structure-aware
//!   mutation (re-encode a protobuf with a grown dimension, fix a file's CRC after changing
//!   its payload, …) is mixed with;
//! * [`Campaign`]: runs the target on the corpus, then on mutants for a time budget, catching
//!   panics, naming hangs, counting how inputs were refused, and failing with every finding
//!   saved to a file;
//! * [`CappedAlloc`]: a global allocator for fuzz test binaries that refuses any single
//!   allocation above a cap (so "a file declares a 10¹² element tensor" aborts the test
//!   instead of the machine swapping) and reports the peak of live heap bytes;
//! * [`scratch`]: the scratch directory a test works in, kept only when it fails;
//! * [`cli`]: every value flag of a command, from its `--help`, given NaN, ±inf, 0, −1, 1e300,
//!   u64::MAX and seeded numbers, must exit 0 or with a clear error (never a panic, an abort
//!   or a hang).
//!
//! Why not cargo-fuzz: libFuzzer needs a nightly compiler, CI builds on stable, and the suite
//! must run each target for a bounded ≈ 30 s. The same targets run for hours by hand with
//! `D3RQ_FUZZ_SECONDS`; every case is reproducible from its seed and index
//! (`D3RQ_FUZZ_SEED`, `D3RQ_FUZZ_CASE`).
#![warn(missing_docs)]

mod alloc;
mod campaign;
pub mod cli;
mod mutate;
pub mod scratch;

pub use alloc::CappedAlloc;
pub use campaign::{Campaign, Findings, Outcome, Report};
pub use mutate::Mutator;
