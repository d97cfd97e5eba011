//! How a remote actor runs: what the `actor` binary's flags set.

use std::time::Duration;

/// How a remote actor runs.
#[derive(Debug, Clone)]
pub struct ActorOptions {
    /// The broker's URL.
    pub url: String,
    /// The run to join (default: the one most recently started on the broker).
    pub run: Option<String>,
    /// How long to wait for a learner that is not (or no longer) there before exiting; also
    /// how long an unreachable broker is retried.
    pub learner_timeout: Duration,
    /// How often to look for a newer policy version within an episode (one is also fetched
    /// between episodes): each fetch moves the whole policy (MBs for pixels), so this sets the
    /// broker's outgoing bandwidth per actor.
    pub policy_every: Duration,
}
