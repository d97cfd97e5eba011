//! One module per DMC domain, each exporting its `TASKS`.

pub mod acrobot;
pub mod ball_in_cup;
pub mod cartpole;
pub mod cheetah;
pub mod finger;
pub mod fish;
pub mod hopper;
pub mod humanoid;
pub mod manipulator;
pub mod pendulum;
pub mod quadruped;
pub mod reacher;
pub mod swimmer;
pub mod walker;
