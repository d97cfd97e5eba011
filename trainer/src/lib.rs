//! D3rQ: DrQ-v2 with a D4PG-style categorical double critic, trained with libtorch (tch) on
//! DeepMind Control Suite tasks. The algorithm is specified in `../shared/D3RQ.md`; where it is
//! silent, DrQ-v2 (facebookresearch/drqv2) is the reference.
//!
//! Rooms: [`config`] (layered TOML), [`obs_shape`] (what one observation is), [`env`] (the
//! environments a run acts in, actor processes' env workers), [`nets`] (encoder, actor, critic),
//! `distributional` (support, C51 projection, losses), [`agent`] (update step), `optim` (Adam
//! with visible state), [`augment`] (random shift), [`replay`] (frame store, sampling, prefetch
//! thread), `memory` (the process allocator, tuned for the update), [`schedule`] (σ schedules),
//! [`rng`] (serialisable RNG), [`device`] (CPU/CUDA, threads), [`train`] (the training loops, run
//! logs, evaluations), [`run_dir`] (a run's directory), [`checkpoint`] and [`container`] (the
//! checkpoint and saved-replay file format), [`csv_log`] and [`plot`] (CSV logs, PNG curves),
//! [`export`] (ONNX export of the policy), [`compare`] (curves of several runs and a published
//! reference), [`report`] (many runs with interval estimates, rliable's conventions), [`broker`]
//! (remote actors through Redis), [`fsio`] and [`temp_file`] (atomic writes, temporaries that never
//! outlive their use), `run_lock` (one trainer per run directory), [`binaries`] (what the
//! `trainer` and `trainer-lab` binaries share). `distributional`, `optim`, `memory` and
//! `run_lock` are rooms of this crate only (`pub(crate)`): nothing outside it calls them.

#![warn(missing_docs)]

// What an actor is (no libtorch), used here under the paths it had before it moved.
pub use acting::{obs_shape, rng, schedule};
pub mod agent;
pub mod augment;
pub mod binaries;
pub mod broker;
pub mod checkpoint;
pub mod compare;
pub mod config;
pub mod container;
pub mod csv_log;
pub mod device;
pub(crate) mod distributional;
pub mod env;
pub mod export;
pub mod fsio;
pub(crate) mod memory;
pub mod nets;
pub(crate) mod optim;
pub mod plot;
pub mod replay;
pub mod report;
pub mod run_dir;
pub(crate) mod run_lock;
pub mod temp_file;
pub mod train;

/// Tests run in parallel on a shared 2-core machine: libtorch's OpenMP teams (one per calling
/// thread) spin against each other, so each torch test uses one intra-op thread.
#[cfg(test)]
pub(crate) fn test_threads() {
    tch::set_num_threads(1);
}
