//! The DeepMind Control Suite, natively on MuJoCo 2.2: the same tasks, observations, rewards
//! and reset distributions for the same seed as dm_control.
//!
//! The models live in the workspace's `xml/` folder; the few that dm_control builds in code
//! are built by [`models`]. Seeding uses [`rng::RandomState`], a bit-exact port of numpy's
//! legacy generator, so `reset(seed)` reproduces `suite.load(..., task_kwargs={'random': seed})`.
#![warn(missing_docs)]

pub mod rng;
