//! The remote actor (`actor --broker URL`): on any machine that reaches the learner's broker,
//! it joins the run, acts with each published policy version — the exported ONNX on the
//! runtime's native engine — and sends whole episodes back. It links no libtorch: what an
//! actor machine installs is this binary, MuJoCo and the task models.
//!
//! Rooms: [`remote`] (join, rate limits, policy versions, the acting loop), [`error`].

#![warn(missing_docs)]

pub mod error;
pub mod remote;

pub use error::ActorError;
pub use remote::{run_actor, ActorOptions, ActorSummary};
