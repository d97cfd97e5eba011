//! The registry of all tasks: lookup by name (`cartpole_swingup`) and the list.

use crate::domains;
use crate::error::{Error, Result};
use crate::task::TaskDef;

/// Every domain's task table, in the order `dmc list` prints them.
const DOMAINS: &[&[TaskDef]] = &[
    domains::cartpole::TASKS,
    domains::swimmer::TASKS,
    domains::pendulum::TASKS,
    domains::acrobot::TASKS,
    domains::cheetah::TASKS,
    domains::reacher::TASKS,
    domains::finger::TASKS,
    domains::ball_in_cup::TASKS,
    domains::walker::TASKS,
    domains::hopper::TASKS,
    domains::quadruped::TASKS,
    domains::fish::TASKS,
    domains::manipulator::TASKS,
    domains::humanoid::TASKS,
];

/// All tasks.
pub fn all() -> impl Iterator<Item = &'static TaskDef> {
    DOMAINS.iter().flat_map(|d| d.iter())
}

/// The task named `name` ("domain_task").
pub fn get(name: &str) -> Result<&'static TaskDef> {
    all()
        .find(|d| d.name() == name)
        .ok_or_else(|| Error::UnknownTask {
            name: name.to_string(),
            known: all().map(|d| d.name()).collect::<Vec<_>>().join(", "),
        })
}
