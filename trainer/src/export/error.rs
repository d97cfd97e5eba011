//! Why an export failed.

use std::path::PathBuf;

use runtime::contract::ContractError;

use crate::checkpoint::CheckpointError;
use crate::config::ConfigError;
use crate::fsio::WriteError;

/// An export that could not be done, naming the thing and the fix.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// The metadata breaks the ONNX contract.
    #[error("policy metadata: {0}")]
    Metadata(#[from] ContractError),
    /// The metadata and the network disagree (observation shape, action size).
    #[error("policy metadata does not match the network: {0}")]
    MetadataMismatch(String),
    /// A network tensor has an unexpected shape.
    #[error("weight `{name}` has shape {got:?} but the graph needs {expected:?}")]
    WeightShape {
        /// The initializer's name.
        name: String,
        /// Its shape.
        got: Vec<i64>,
        /// The shape the graph needs there.
        expected: Vec<i64>,
    },
    /// A network tensor holds NaN or infinity.
    #[error("weight `{name}` element {index} is {value}: the policy diverged or the checkpoint is corrupt; export an earlier checkpoint")]
    NonFiniteWeight {
        /// The initializer's name.
        name: String,
        /// First non-finite element.
        index: usize,
        /// Its value.
        value: f32,
    },
    /// libtorch could not hand a tensor to the host.
    #[error("reading weight `{name}`: {source}")]
    Weight {
        /// The initializer's name.
        name: String,
        /// libtorch's error.
        source: tch::TchError,
    },
    /// The network does not form a graph the exporter can write.
    #[error("cannot build the policy graph: {0}")]
    Graph(String),
    /// The file could not be written.
    #[error(transparent)]
    Write(#[from] WriteError),
    /// The written file does not load in the runtime, or does not compute what the network
    /// computes: an exporter bug, so the file is not put in place.
    #[error("the exported policy failed its check and was not written to {path}: {reason}")]
    Verify {
        /// The requested output path.
        path: PathBuf,
        /// What went wrong.
        reason: String,
    },
    /// The run directory or checkpoint to export from is unusable.
    #[error("{path}: {reason}")]
    Source {
        /// The run directory or checkpoint.
        path: PathBuf,
        /// What is wrong and what to do.
        reason: String,
    },
    /// The checkpoint could not be read.
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    /// The run's configuration is invalid.
    #[error(transparent)]
    Config(#[from] ConfigError),
    /// The task could not be built (for its action bounds and state size).
    #[error("task: {0}")]
    Task(#[from] dmc::Error),
    /// libtorch failed while preparing the policy.
    #[error("libtorch: {0}")]
    Torch(#[from] tch::TchError),
}
