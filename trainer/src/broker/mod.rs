//! Scale-out through Redis (DESIGN.md, "Scale-out"): remote actors (the `actor` binary) on any
//! machine feed one learner. The wire and the learner's side of it are the `broker` crate,
//! re-exported here for the trainer's paths.

pub use ::broker::{error, keys, learner, link, pace, policy, send, setup, wire};

pub use ::broker::{
    decode_episode, encode_episode, ActorSetup, BrokerCursor, BrokerError, EpisodeInfo,
    LearnerBroker, Received, RunDescription, RunShape, WireError, PROTOCOL_VERSION,
};

use crate::config::{Config, ConfigError};
use crate::env::env_spec;

/// What the learner of `config` tells the broker about its run: the config, and what its
/// actors build and act with.
pub fn run_description(config: &Config) -> Result<RunDescription, ConfigError> {
    let exploration = acting::Exploration {
        schedule: config.schedule()?,
        seed_steps: config.seed_steps(),
    };
    Ok(RunDescription {
        config_toml: config.to_toml(),
        actor: ActorSetup::new(&env_spec(config), &exploration, config.seed),
    })
}
