//! The one error type of this crate.

use std::path::PathBuf;

/// Everything that can go wrong when loading, simulating or rendering.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// MuJoCo could not load or compile a model; `message` is MuJoCo's own text, which
    /// names the element and line at fault.
    #[error("cannot load MuJoCo model {source_name}: {message}")]
    Load {
        /// The file path, or `<string>` for XML given as a string.
        source_name: String,
        /// MuJoCo's message.
        message: String,
    },
    /// A model file that does not exist or cannot be read.
    #[error("cannot read MuJoCo model {path}: {reason}. Check the path; models of this project live in xml/")]
    Unreadable {
        /// The path that was asked for.
        path: PathBuf,
        /// Why it could not be read.
        reason: String,
    },
    /// MuJoCo raised a fatal error (`mju_error`) inside a call; the call was abandoned.
    #[error("MuJoCo error in {call}: {message}")]
    Mujoco {
        /// The C function that raised it.
        call: &'static str,
        /// MuJoCo's message.
        message: String,
    },
    /// A name that the model does not define.
    #[error("the model has no {kind} named '{name}' (known: {known})")]
    UnknownName {
        /// The kind of object (body, joint, ...).
        kind: &'static str,
        /// The name asked for.
        name: String,
        /// The names the model does have, for the message.
        known: String,
    },
    /// An object id outside the model's range.
    #[error("{kind} id {id} is out of range: the model has {count}")]
    BadId {
        /// The kind of object.
        kind: &'static str,
        /// The id asked for.
        id: usize,
        /// How many the model has.
        count: usize,
    },
    /// A vector or buffer of the wrong length.
    #[error("{what} has length {got}, expected {expected}")]
    BadLength {
        /// What was passed.
        what: &'static str,
        /// Its length.
        got: usize,
        /// The length required.
        expected: usize,
    },
    /// The model is shared by several `Data` (an `Arc` with other owners), so it cannot be edited.
    #[error("the model is shared by other Data instances and cannot be edited; give this Data its own copy (Model::clone)")]
    ModelShared,
    /// Offscreen rendering could not be set up or a frame could not be rendered.
    #[error("rendering: {0}")]
    Render(String),
    /// A string with an interior NUL byte, which C cannot take.
    #[error("{0} contains a NUL byte")]
    Nul(&'static str),
}

/// Shorthand for results of this crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;
