//! `trainer compare`: evaluation curves of several runs, grouped by task, critic and
//! observation kind, as mean ± std over each group's seeds, beside a published reference
//! (DrQ-v2's curve CSVs); a table of returns at chosen frames ([`table`]) and a plot
//! ([`crate::plot::write_bands`]).

use std::path::PathBuf;

mod load;
mod stats;
pub mod table;

pub use load::{load_reference, load_run, run_group, SeedCurve};
pub use stats::{group, value_at, Group, Summary};

/// Why curves could not be read.
#[derive(Debug, thiserror::Error)]
pub enum CompareError {
    /// The directory has no config.toml.
    #[error("{path} is not a run directory (no config.toml): pass directories that `trainer train` made, e.g. runs/cartpole_balance/20261216_080000_s1")]
    NotARun {
        /// The directory.
        path: PathBuf,
    },
    /// Its config.toml did not parse.
    #[error("{path}: {reason}")]
    Config {
        /// The file.
        path: PathBuf,
        /// What was wrong.
        reason: String,
    },
    /// A file could not be read.
    #[error("cannot read {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A CSV row or header is not what the format says.
    #[error("{path}, line {line}: {reason}")]
    Malformed {
        /// The file.
        path: PathBuf,
        /// 1-based line.
        line: u64,
        /// What was wrong.
        reason: String,
    },
    /// Nothing to compare in a file.
    #[error("{path}: {what}")]
    Empty {
        /// The file.
        path: PathBuf,
        /// What is missing.
        what: String,
    },
}
