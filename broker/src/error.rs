//! Errors of the broker link, the wire formats and the remote actor.

use std::time::Duration;

/// Why a broker operation failed.
#[derive(Debug, thiserror::Error)]
pub enum BrokerError {
    /// The URL does not parse as a Redis URL.
    #[error("--broker {url}: {reason} (expected redis://[:PASSWORD@]HOST:PORT[/DB])")]
    Url {
        /// The URL, password hidden.
        url: String,
        /// The parser's message.
        reason: String,
    },
    /// The server could not be reached for the whole retry window.
    #[error(
        "the broker {url} was unreachable for {:.0} s ({reason}); is redis-server running there \
         (`redis-server --port PORT`)?",
        waited.as_secs_f64()
    )]
    Unreachable {
        /// The URL, password hidden.
        url: String,
        /// How long it was retried.
        waited: Duration,
        /// The last connection error.
        reason: String,
    },
    /// Something answers at the address, but not as a Redis server (an HTTP server, say).
    #[error(
        "the broker {url}: {addr} answers, but it is not a Redis server ({reason}); give the \
         address and port of redis-server (its default port is 6379)"
    )]
    NotRedis {
        /// The URL, password hidden.
        url: String,
        /// host:port.
        addr: String,
        /// The client's parse error.
        reason: String,
    },
    /// A wait for an unreachable broker was ended by a stop request (Ctrl-C, SIGTERM).
    #[error(
        "stopped while waiting for the broker {url} ({what}, unreachable for {:.0} s)",
        waited.as_secs_f64()
    )]
    Interrupted {
        /// The URL, password hidden.
        url: String,
        /// What was being done.
        what: &'static str,
        /// How long it had waited.
        waited: Duration,
    },
    /// The server refused the credentials.
    #[error("the broker {url} refused the login ({reason}); give its password in the URL: redis://:PASSWORD@HOST:PORT")]
    Auth {
        /// The URL, password hidden.
        url: String,
        /// The server's message.
        reason: String,
    },
    /// A command failed for a reason other than the connection.
    #[error("broker {url}: {what} failed: {reason}")]
    Command {
        /// The URL, password hidden.
        url: String,
        /// What was being done.
        what: &'static str,
        /// The server's message.
        reason: String,
    },
    /// No run to join.
    #[error("{0}")]
    NoRun(String),
    /// The run's description cannot be used by this build.
    #[error("run {run} on the broker: {reason}")]
    Run {
        /// The run id.
        run: String,
        /// What is wrong.
        reason: String,
    },
    /// The learner stopped publishing its heartbeat.
    #[error(
        "the learner of run {run} has not been seen for {:.0} s (its heartbeat key expired); \
         start `actor` again once the learner runs (`trainer train --resume RUN_DIR --broker URL`)",
        waited.as_secs_f64()
    )]
    LearnerGone {
        /// The run id.
        run: String,
        /// How long the actor waited.
        waited: Duration,
    },
    /// A message did not decode.
    #[error(transparent)]
    Wire(#[from] WireError),
}

/// Why a message from the broker was dropped (each names what it expected).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WireError {
    /// Not one of our messages.
    #[error("not a d3rq {what} message (bad magic)")]
    Magic {
        /// Episode or policy.
        what: &'static str,
    },
    /// Another protocol version.
    #[error("protocol version {got}, this build speaks {expected}: run the same d3rq version on every machine")]
    Version {
        /// The message's version.
        got: u32,
        /// Ours.
        expected: u32,
    },
    /// The message belongs to another run.
    #[error("from run {got:?}, not this run ({expected:?})")]
    WrongRun {
        /// The message's run.
        got: String,
        /// Ours.
        expected: String,
    },
    /// The message's task, observation or action shape does not match the run's.
    #[error("{what} {got}, the run has {expected}")]
    WrongShape {
        /// Which field.
        what: &'static str,
        /// The message's value.
        got: String,
        /// The run's.
        expected: String,
    },
    /// Truncated, corrupted or inconsistent content.
    #[error("corrupt: {0}")]
    Corrupt(String),
}
