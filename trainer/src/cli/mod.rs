//! Subcommands of the `trainer` binary (the research commands are `trainer-lab`'s:
//! `src/bin/trainer-lab/`).

pub mod compare_cmd;
pub mod config_args;
pub mod export_cmd;
pub mod report_cmd;
pub mod train_cmd;
