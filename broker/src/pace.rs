//! Remote actors paced step by step, as the local actor threads are. Each actor reports the
//! steps of its episode in progress every [`REPORT_EVERY`] steps (its field of the run's
//! `acting` hash, deleted in the transaction that sends the episode); the learner counts them
//! with the steps it has taken in, so it updates while episodes are being acted (DrQ-v2's one
//! update per `update_every_steps` steps), and publishes two bounds on the steps counted: one
//! to start an episode, one to go on within it. Past the seed phase both hold every actor
//! within a report or two of the ratio, acting with a policy a few updates old; in the seed
//! phase actors start episodes only while those counted will not fill the replay for the first
//! update, and finish the ones they are in. The steps sent and not yet read from the stream
//! count too: the learner reads them (`sent_steps` against the steps it took in) for its own
//! count, and each actor adds them itself against the bounds, fresher than the learner's last
//! publish (a learner busy with an update publishes late).
//!
//! Counted only once they arrived, whole episodes were acted one episode ahead of the learner
//! with a policy an episode old, and a run's last episodes got no updates at all: a state
//! cartpole_balance run of 12k frames with two remote actors did 1254 of its 2000 updates.

/// Steps between an actor's progress reports (one round trip each, with the rate limiter's
/// bound read in the same pipeline).
pub const REPORT_EVERY: u64 = 16;

/// How many steps beyond the learner's ratio `actors` remote actors acting now may go: one
/// report's steps each, since the learner sees an actor's progress only at its reports.
pub fn lead(actors: u64) -> u64 {
    REPORT_EVERY * actors.max(1)
}

/// Remote steps acted but not yet taken in by the learner, as it last read them.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct InFlight {
    /// Steps of the episodes in progress.
    pub acting: u64,
    /// Steps of the episodes sent and not yet read from the stream.
    pub in_stream: u64,
    /// Actors that reported an episode in progress.
    pub actors: u64,
}

impl InFlight {
    /// All of them: the steps that will reach the replay without a new episode started.
    pub fn steps(&self) -> u64 {
        self.acting + self.in_stream
    }
}
