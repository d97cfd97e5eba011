//! The runtime's error type.

use crate::contract::{ContractError, ElemType, ObsKind};
use std::path::PathBuf;

/// Everything that can go wrong loading or running a policy.
#[derive(Debug, thiserror::Error)]
pub enum RuntimeError {
    /// The model file could not be read.
    #[error(
        "cannot read policy file {path}: {source} (check the path given to --model / Policy::load)"
    )]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The bytes are not an ONNX model (or the file is truncated).
    #[error("{path} is not a valid ONNX model ({reason}); the file may be truncated or not an .onnx file: re-export or re-download it")]
    NotOnnx {
        /// The file.
        path: PathBuf,
        /// What the decoder said.
        reason: String,
    },
    /// The graph uses an operator the runtime cannot run.
    #[error("{path}: operator `{op}` (node `{node}`) is not supported by this runtime (tract-onnx 0.23); export the model without it")]
    UnsupportedOperator {
        /// The file.
        path: PathBuf,
        /// The ONNX operator type (with its domain when not the default one).
        op: String,
        /// The node's name.
        node: String,
    },
    /// The model's inputs or outputs are not what a policy needs.
    #[error("{path}: {what}")]
    BadSignature {
        /// The file.
        path: PathBuf,
        /// What is wrong and what was expected.
        what: String,
    },
    /// The d3rq metadata is malformed.
    #[error("{path}: {source}")]
    Metadata {
        /// The file.
        path: PathBuf,
        /// The contract violation.
        source: ContractError,
    },
    /// The policy was trained for another task than the one asked for.
    #[error("{path} is a policy for task `{found}`, not `{expected}`: pick the matching policy file or drop the task option")]
    TaskMismatch {
        /// The file.
        path: PathBuf,
        /// Task the caller wants.
        expected: String,
        /// Task in the file's metadata.
        found: String,
    },
    /// The policy consumes another kind of observation than the caller said.
    #[error("{path} takes {found} observations, but {expected} observations were asked for")]
    ObsKindMismatch {
        /// The file.
        path: PathBuf,
        /// Kind the caller wants.
        expected: ObsKind,
        /// Kind of the file.
        found: ObsKind,
    },
    /// tract could not load, type or optimise the graph.
    #[error("{path}: the model cannot be prepared for inference: {reason}")]
    Prepare {
        /// The file.
        path: PathBuf,
        /// tract's error chain.
        reason: String,
    },
    /// An observation of the wrong length was given to `act`.
    #[error("observation has {got} elements but the policy input {shape:?} needs {expected}")]
    ObservationSize {
        /// Elements expected.
        expected: usize,
        /// Elements given.
        got: usize,
        /// The input shape (batch dimension included).
        shape: Vec<usize>,
    },
    /// An observation of the wrong element type was given to `act`.
    #[error("observation is {got} but the policy input is {expected}; pass {expected} data")]
    ObservationType {
        /// Type the model takes.
        expected: ElemType,
        /// Type given.
        got: ElemType,
    },
    /// A state observation holds a NaN or an infinity.
    #[error("observation element {index} is {value}; observations must be finite")]
    NonFiniteObservation {
        /// Position in the observation.
        index: usize,
        /// The value.
        value: f32,
    },
    /// The policy produced a NaN or an infinity.
    #[error("policy output element {index} is {value}: the model produced a non-finite action (corrupt weights or out-of-range observation); not actuating it")]
    NonFiniteAction {
        /// Position in the action.
        index: usize,
        /// The value.
        value: f32,
    },
    /// Running the graph failed.
    #[error("inference failed: {0}")]
    Inference(String),
    /// A team of threads on one observation could not be set up.
    #[error("{threads} threads per observation: {reason}")]
    IntraThreads {
        /// Threads asked for.
        threads: usize,
        /// Why not.
        reason: String,
    },
    /// A new policy version cannot replace the running one ([`crate::PolicyUpdater::offer`]).
    #[error(
        "policy version {version} refused: {reason}; the running policy keeps the version it has"
    )]
    VersionRefused {
        /// The version offered.
        version: u64,
        /// Why not.
        reason: String,
    },
}

/// Result with [`RuntimeError`].
pub type Result<T, E = RuntimeError> = std::result::Result<T, E>;
