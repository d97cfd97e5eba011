//! Subcommands of the `trainer` binary.

pub mod bench_acting;
pub mod bench_broker;
pub mod bench_update;
pub mod bounded;
pub mod compare_cmd;
pub mod config_args;
pub mod export_cmd;
pub mod parity_bundle;
pub mod precision_check;
pub mod profile_update;
pub mod stop_signals;
pub mod train_cmd;
