//! Subcommands of the `trainer` binary.

pub mod config_args;
