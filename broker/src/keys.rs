//! Where a run lives on the broker: every key of a run starts with `d3rq:run:{id}:`, so runs
//! share a server without reading each other's data.

/// The id of the run most recently started on this broker (what `actor` joins by default).
pub const CURRENT_RUN: &str = "d3rq:current";

/// The ids of every run started on this broker.
pub const RUNS: &str = "d3rq:runs";

/// The keys of one run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunKeys {
    prefix: String,
}

impl RunKeys {
    /// The keys of run `id`.
    pub fn new(id: &str) -> Self {
        Self {
            prefix: format!("d3rq:run:{id}:"),
        }
    }

    fn key(&self, name: &str) -> String {
        format!("{}{name}", self.prefix)
    }

    /// Hash: protocol version, config TOML, actor setup (JSON), state.
    pub fn meta(&self) -> String {
        self.key("meta")
    }

    /// String with an expiry the learner keeps renewing: present while the learner runs.
    pub fn alive(&self) -> String {
        self.key("alive")
    }

    /// Hash: `version` and `blob` of the newest policy version (its exported ONNX, framed).
    pub fn policy(&self) -> String {
        self.key("policy")
    }

    /// Hash: `steps` (the actors' steps the learner counts, but those in the stream: taken
    /// in, and in episodes in progress), `remote` (the remote actors' steps taken in), and the
    /// rate limiter's bounds on them plus the stream's, `allowed` (to start an episode) and
    /// `within` (to go on within one).
    pub fn limits(&self) -> String {
        self.key("limits")
    }

    /// Counter: steps remote actors sent (raised with each episode, in the same transaction),
    /// so that the learner and the actors count the episodes still in the stream.
    pub fn sent_steps(&self) -> String {
        self.key("sent_steps")
    }

    /// Hash: per actor id, the steps of its episode in progress ([`crate::pace`]); the field
    /// goes with the episode's send.
    pub fn acting(&self) -> String {
        self.key("acting")
    }

    /// Stream of finished episodes (field `e`).
    pub fn episodes(&self) -> String {
        self.key("episodes")
    }

    /// Counter handing out actor ids.
    pub fn next_actor(&self) -> String {
        self.key("next_actor")
    }
}

/// Fields of the meta hash.
pub mod meta {
    /// Protocol version (decimal).
    pub const PROTOCOL: &str = "protocol";
    /// The run's resolved config as TOML (for people: actors read [`ACTOR`]).
    pub const CONFIG: &str = "config";
    /// What actors build and act with, as JSON (`crate::setup::ActorSetup`).
    pub const ACTOR: &str = "actor";
    /// `running` or `finished`.
    pub const STATE: &str = "state";
    /// Value of [`STATE`] once the learner reached its frames.
    pub const FINISHED: &str = "finished";
    /// Value of [`STATE`] while it trains.
    pub const RUNNING: &str = "running";
}
