//! d3rq's policy runtime: loads an ONNX policy (exported by d3rq's trainer or anyone else),
//! runs it one observation at a time without allocating, and provides the pieces of a
//! fixed-rate control loop (deadline scheduler, latency statistics). Its C library is the
//! `runtime-c` crate (`libd3rq_runtime.so`).
//!
//! * [`contract`]: the ONNX contract between exporter and runtime (names, metadata keys).
//! * [`Policy`]: load, validate, act; [`PolicyUpdater`]: new versions for a running policy,
//!   taken between two actions without allocating.
//! * [`schedule`]: fixed-rate scheduling by absolute deadline.
//! * [`stats`]: per-stage latency percentiles, as a table or JSON.
//! * [`realtime`]: SCHED_FIFO priority, locked memory and CPU pinning for the loop's thread.
//! * [`onnx_proto`]: building ONNX graphs (what the trainer exports with).
//! * [`batch`]: a graph's symbolic batch dimension bound to the batch the runtime runs.
//! * [`flags`]: validated durations and rates for flags and config values.
//! * [`limits`]: the largest tensors a model file may make the runtime allocate.
//!
//! No libtorch: the only inference dependency is tract-onnx (parsing, and the fallback
//! engine for graphs the native engine does not cover).
#![warn(missing_docs)]

pub mod batch;
pub mod contract;
pub(crate) mod engine;
mod error;
pub mod flags;
pub mod limits;
pub mod model_file;
pub mod onnx_proto;
mod policy;
pub mod realtime;
pub mod schedule;
pub mod stats;

pub use contract::{ElemType, ObsKind, PolicyMetadata};
/// How the convolution kernels block an output row into register blocks of pixels (the
/// trainer's native convolutions use the same rule).
pub use engine::kernels::conv::block_for as conv_row_block;
pub use engine::kernels::Isa;
pub use engine::EngineKind;
pub use error::{Result, RuntimeError};
pub use policy::{
    EngineChoice, LoadOptions, Obs, Policy, PolicyInfo, PolicyModel, PolicyUpdater,
    WeightPrecision, BF16_TOLERANCE,
};
