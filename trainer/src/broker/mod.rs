//! Scale-out through Redis (DESIGN.md, "Scale-out"): remote actors on any machine feed one
//! learner. Per run, the broker holds its description (config, shapes), a heartbeat, the
//! newest weights (a versioned hash), the rate limiter's bounds and a stream of whole episodes.
//! Rooms: [`link`] (a connection that reconnects), [`keys`] (the key layout), [`wire`] and
//! [`weights`] (message formats), [`learner`] (the learner's side), [`actor`] (`trainer actor`).

pub mod actor;
pub mod error;
pub mod keys;
pub mod learner;
pub mod link;
pub mod weights;
pub mod wire;

pub use actor::{run_actor, ActorOptions, ActorSummary};
pub use error::{BrokerError, WireError};
pub use learner::{BrokerCursor, LearnerBroker, Received};
pub use wire::{decode_episode, encode_episode, EpisodeInfo, RunShape, PROTOCOL_VERSION};
