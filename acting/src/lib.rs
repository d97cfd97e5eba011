//! What an actor is, with no libtorch: the environment it drives ([`env`]), the observation
//! shape ([`obs_shape`]), DrQ-v2's exploration ([`explore`], σ by [`schedule`]), its random
//! stream ([`rng`]), the episode it records ([`episode`]) and the core that holds them with the
//! policy it acts with on the runtime ([`actor`]). The trainer's learner and every actor —
//! in-process, in an actor process, on another machine — share these; only the learner links
//! libtorch.

#![warn(missing_docs)]

pub mod actor;
pub mod env;
pub mod episode;
pub mod explore;
pub mod obs_shape;
pub mod rng;
pub mod schedule;
pub mod stop;

pub use actor::{ActError, Actor, Exploration, Stepped};
