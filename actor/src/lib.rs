//! The remote actor (`actor --broker URL`): on any machine that reaches the learner's broker,
//! it joins the run, acts with each published policy version — the exported ONNX on the
//! runtime's native engine — and sends whole episodes back. It links no libtorch: what an
//! actor machine installs is this binary, MuJoCo and the task models.
//!
//! Rooms: [`remote`] (the acting loop), [`options`] (how it runs), `policy_loader` (policy
//! versions onto the runtime), `join` (the run on the broker: joining, the rate limiter's
//! gate, fetching a version, sending an episode), [`follow`] (a run's policy versions for a
//! loop that only follows them: `runtime run --follow`), [`error`].

#![warn(missing_docs)]

pub mod error;
pub mod follow;
mod join;
pub mod options;
mod policy_loader;
pub mod remote;

pub use error::ActorError;
pub use follow::Follower;
pub use options::ActorOptions;
pub use remote::{run_actor, ActorSummary};
