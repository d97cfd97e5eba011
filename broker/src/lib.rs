//! The wire between a learner and its remote actors through Redis (DESIGN.md, "Scale-out"),
//! with no libtorch: per run, the broker holds its description (config, the actors' setup), a
//! heartbeat, the newest policy version, the rate limiter's bounds and a stream of whole
//! episodes. Rooms: [`link`] (a connection that reconnects and says what it waits for),
//! [`keys`] (the key layout), [`wire`] (episode messages), [`policy`] (policy-version
//! messages), [`setup`] (what actors build and act with), [`send`] (an actor's episode into
//! the stream), [`pace`] (remote actors held to the ratio step by step), [`learner`] (the learner's side: publish, heartbeat, limits, read the stream),
//! [`error`]. The actor's loop is the `actor` crate; the trainer uses [`learner`]. This crate
//! imports nothing from either.

#![warn(missing_docs)]

pub mod error;
pub mod keys;
pub mod learner;
pub mod link;
pub mod pace;
pub mod policy;
pub mod send;
pub mod setup;
pub mod wire;

pub use error::{BrokerError, WireError};
pub use learner::{BrokerCursor, LearnerBroker, Received, RunDescription};
pub use setup::ActorSetup;
pub use wire::{decode_episode, encode_episode, EpisodeInfo, RunShape, PROTOCOL_VERSION};
