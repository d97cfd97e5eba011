//! Scale-out through Redis (DESIGN.md, "Scale-out"): remote actors on any machine feed one
//! learner. The wire itself (link, keys, message formats) is the `broker` crate, re-exported
//! here; this module holds the learner's side ([`learner`]) and `trainer actor` ([`actor`]).

pub use ::broker::{error, keys, link, weights, wire};

pub mod actor;
pub mod learner;

pub use ::broker::{
    decode_episode, encode_episode, BrokerError, EpisodeInfo, RunShape, WireError, PROTOCOL_VERSION,
};
pub use actor::{run_actor, ActorOptions, ActorSummary};
pub use learner::{BrokerCursor, LearnerBroker, Received};
