//! The wire between a learner and its remote actors through Redis (DESIGN.md, "Scale-out"),
//! with no libtorch: per run, the broker holds its description (config, shapes), a heartbeat,
//! the newest policy version, the rate limiter's bounds and a stream of whole episodes.
//! Rooms: [`link`] (a connection that reconnects and says what it waits for), [`keys`] (the key
//! layout), [`wire`] (episode messages), [`weights`] (policy-version messages), [`error`].
//! The learner's side and the actor's loop live with them (`trainer::broker`); this crate
//! imports nothing from either.

#![warn(missing_docs)]

pub mod error;
pub mod keys;
pub mod link;
pub mod weights;
pub mod wire;

pub use error::{BrokerError, WireError};
pub use weights::HostWeights;
pub use wire::{decode_episode, encode_episode, EpisodeInfo, RunShape, PROTOCOL_VERSION};
