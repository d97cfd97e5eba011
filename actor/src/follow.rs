//! A run's policy versions for a loop that only follows them (`runtime run --follow`, a
//! deployed control process): it joins the run as an actor does — the run id, the protocol
//! version, the actors' setup — without taking an actor id or sending anything, and fetches
//! each version the learner publishes.

use broker::link::Watch;

use crate::error::ActorError;
use crate::join::Joined;
use crate::options::ActorOptions;

/// One run's published policy versions, read from the broker.
pub struct Follower {
    joined: Joined,
    task: String,
}

impl Follower {
    /// Joins the run `options` names (or the one started last), waiting for it up to
    /// `options.learner_timeout`; `watch` hears about (and can end) every wait for the broker,
    /// `log` about the wait for the run.
    pub fn join(
        options: &ActorOptions,
        watch: Watch,
        log: &mut dyn FnMut(&str),
    ) -> Result<Follower, ActorError> {
        let (joined, setup) = Joined::join(options, watch, log)?;
        Ok(Follower {
            joined,
            task: setup.task,
        })
    }

    /// The run id.
    pub fn run(&self) -> &str {
        &self.joined.run
    }

    /// The run's task (what its policies act on).
    pub fn task(&self) -> &str {
        &self.task
    }

    /// The version the learner published last and its ONNX (what `trainer export` writes), if
    /// it is not `have`. The link reconnects by itself; an error means the broker stayed away
    /// for longer than the learner timeout, or sent something that is not a policy.
    pub fn newer(&mut self, have: u64) -> Result<Option<(u64, Vec<u8>)>, ActorError> {
        self.joined.newer_onnx(have)
    }
}
