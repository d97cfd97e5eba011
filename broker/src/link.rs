//! One connection to the broker that survives the server going away: every command runs
//! through [`Link::call`], which reconnects with exponential backoff (0.1 s doubling to 2 s)
//! for up to the link's retry window and only then reports the broker unreachable. A watched
//! link ([`Watch`]) says what it waits for when the wait begins and every 10 s after, and ends
//! the wait when its stop request is made (Ctrl-C, SIGTERM).

use std::sync::Arc;
use std::time::{Duration, Instant};

use redis::{Client, Connection, RedisError, RedisResult};

use crate::error::BrokerError;
use acting::stop::StopRequest;

/// How often a wait says it is still waiting.
pub const WAIT_REPORT_EVERY: Duration = Duration::from_secs(10);
/// How often a wait looks at its stop request.
const STOP_POLL: Duration = Duration::from_millis(50);

/// Where a watched link's lines go (any thread).
pub type Say = Arc<dyn Fn(&str) + Send + Sync>;

/// Who hears about a link's waits, and what ends them.
#[derive(Clone, Default)]
pub struct Watch {
    /// Ends a wait for the broker early ([`BrokerError::Interrupted`]).
    pub stop: Option<StopRequest>,
    /// Receives "waiting for …" lines as they happen (without it they are kept for
    /// [`Link::take_notes`]).
    pub say: Option<Say>,
}

impl Watch {
    /// A watch that prints its lines on stderr and has no stop request.
    pub fn stderr() -> Watch {
        Watch {
            stop: None,
            say: Some(Arc::new(|line: &str| eprintln!("{line}"))),
        }
    }

    fn stopped(&self) -> bool {
        self.stop.as_ref().is_some_and(StopRequest::is_requested)
    }

    /// Sleeps `d`, or less when the stop request is made meanwhile; returns whether it was.
    pub fn sleep(&self, d: Duration) -> bool {
        let until = Instant::now() + d;
        loop {
            if self.stopped() {
                return true;
            }
            let now = Instant::now();
            if now >= until {
                return false;
            }
            std::thread::sleep(STOP_POLL.min(until - now));
        }
    }
}

const FIRST_BACKOFF: Duration = Duration::from_millis(100);
const MAX_BACKOFF: Duration = Duration::from_secs(2);
/// How long one reply may take before the connection is called dead and rebuilt.
const IO_TIMEOUT: Duration = Duration::from_secs(10);

/// `url` with any password replaced by `***`, for messages and logs.
pub fn redact(url: &str) -> String {
    match (url.find("://"), url.rfind('@')) {
        (Some(scheme), Some(at)) if at > scheme => {
            let userinfo = &url[scheme + 3..at];
            match userinfo.find(':') {
                Some(colon) => format!(
                    "{}{}:***{}",
                    &url[..scheme + 3],
                    &userinfo[..colon],
                    &url[at..]
                ),
                None => url.to_string(),
            }
        }
        _ => url.to_string(),
    }
}

/// A broker connection with reconnection.
pub struct Link {
    client: Client,
    con: Option<Connection>,
    url: String,
    retry_for: Duration,
    notes: Vec<String>,
    down_since: Option<Instant>,
    /// When the wait in progress last said so.
    last_report: Option<Instant>,
    /// A command has succeeded on this link (a parse error before that means the address is
    /// not a Redis server's).
    answered: bool,
    watch: Watch,
}

fn is_connection_error(e: &RedisError) -> bool {
    e.is_io_error() || e.is_connection_dropped() || e.is_timeout() || e.is_connection_refusal()
}

fn is_auth_error(e: &RedisError) -> bool {
    let text = e.to_string();
    text.contains("NOAUTH")
        || text.contains("WRONGPASS")
        || text.contains("invalid password")
        || text.contains("AuthenticationFailed")
}

impl Link {
    /// Parses `url` and connects, retrying for `retry_for` if the server is not up yet.
    pub fn open(url: &str, retry_for: Duration) -> Result<Link, BrokerError> {
        Self::open_watched(url, retry_for, Watch::default())
    }

    /// [`Link::open`] with `watch` hearing about every wait (this one included) and able to
    /// end it.
    pub fn open_watched(url: &str, retry_for: Duration, watch: Watch) -> Result<Link, BrokerError> {
        let shown = redact(url);
        let client = Client::open(url).map_err(|e| BrokerError::Url {
            url: shown.clone(),
            reason: e.to_string(),
        })?;
        let mut link = Link {
            client,
            con: None,
            url: shown,
            retry_for,
            notes: Vec::new(),
            down_since: None,
            last_report: None,
            answered: false,
            watch,
        };
        link.call("connecting", |c| redis::cmd("PING").query::<String>(c))?;
        Ok(link)
    }

    /// The URL, password hidden.
    pub fn url(&self) -> &str {
        &self.url
    }

    /// Messages about lost and regained connections since the last call.
    pub fn take_notes(&mut self) -> Vec<String> {
        std::mem::take(&mut self.notes)
    }

    fn connect(&mut self) -> RedisResult<&mut Connection> {
        if self.con.is_none() {
            let con = self.client.get_connection_with_timeout(IO_TIMEOUT)?;
            con.set_read_timeout(Some(IO_TIMEOUT))?;
            con.set_write_timeout(Some(IO_TIMEOUT))?;
            self.con = Some(con);
        }
        // Just filled.
        self.con
            .as_mut()
            .ok_or_else(|| RedisError::from(std::io::Error::other("connection vanished")))
    }

    /// Runs `f` on the connection, reconnecting (with backoff, for the retry window) while the
    /// server cannot be reached. `what` names the operation in errors.
    pub fn call<T>(
        &mut self,
        what: &'static str,
        mut f: impl FnMut(&mut Connection) -> RedisResult<T>,
    ) -> Result<T, BrokerError> {
        let mut backoff = FIRST_BACKOFF;
        loop {
            let result = self.connect().and_then(&mut f);
            match result {
                Ok(v) => {
                    self.answered = true;
                    self.last_report = None;
                    if let Some(since) = self.down_since.take() {
                        self.note(format!(
                            "broker {}: reconnected after {:.1} s",
                            self.url,
                            since.elapsed().as_secs_f64()
                        ));
                    }
                    return Ok(v);
                }
                Err(e) if is_auth_error(&e) => {
                    return Err(BrokerError::Auth {
                        url: self.url.clone(),
                        reason: e.to_string(),
                    })
                }
                Err(e) if !self.answered && e.kind() == redis::ErrorKind::Parse => {
                    return Err(BrokerError::NotRedis {
                        url: self.url.clone(),
                        addr: self.client.get_connection_info().addr().to_string(),
                        reason: e.to_string(),
                    })
                }
                Err(e) if is_connection_error(&e) => {
                    self.con = None;
                    let since = *self.down_since.get_or_insert_with(Instant::now);
                    let waited = since.elapsed();
                    match self.last_report {
                        None => {
                            self.note(format!(
                                "broker {}: {e}; waiting for it (retrying for up to {:.0} s{})",
                                self.url,
                                self.retry_for.as_secs_f64(),
                                if self.watch.stop.is_some() {
                                    "; Ctrl-C or SIGTERM stops"
                                } else {
                                    ""
                                }
                            ));
                            self.last_report = Some(Instant::now());
                        }
                        Some(t) if t.elapsed() >= WAIT_REPORT_EVERY => {
                            self.note(format!(
                                "broker {}: still unreachable after {:.0} s ({e}); retrying for \
                                 up to {:.0} s",
                                self.url,
                                waited.as_secs_f64(),
                                self.retry_for.as_secs_f64()
                            ));
                            self.last_report = Some(Instant::now());
                        }
                        Some(_) => {}
                    }
                    if waited >= self.retry_for {
                        self.down_since = None;
                        self.last_report = None;
                        return Err(BrokerError::Unreachable {
                            url: self.url.clone(),
                            waited,
                            reason: e.to_string(),
                        });
                    }
                    if self.watch.sleep(backoff) {
                        self.down_since = None;
                        self.last_report = None;
                        return Err(BrokerError::Interrupted {
                            url: self.url.clone(),
                            what,
                            waited: since.elapsed(),
                        });
                    }
                    backoff = (backoff * 2).min(MAX_BACKOFF);
                }
                Err(e) => {
                    return Err(BrokerError::Command {
                        url: self.url.clone(),
                        what,
                        reason: e.to_string(),
                    })
                }
            }
        }
    }

    fn note(&mut self, line: String) {
        match &self.watch.say {
            Some(say) => say(&line),
            None => self.notes.push(line),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn passwords_are_hidden_in_messages() {
        assert_eq!(
            redact("redis://:s3cret@10.0.0.2:6379/1"),
            "redis://:***@10.0.0.2:6379/1"
        );
        assert_eq!(redact("redis://me:s3cret@host"), "redis://me:***@host");
        assert_eq!(redact("redis://127.0.0.1:6379"), "redis://127.0.0.1:6379");
    }

    #[test]
    fn an_unreachable_broker_is_reported_after_the_retry_window() {
        // A port nothing listens on: bind, read the port, close.
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let err = Link::open(
            &format!("redis://127.0.0.1:{port}"),
            Duration::from_millis(300),
        )
        .err()
        .expect("nothing listens there");
        let text = err.to_string();
        assert!(matches!(err, BrokerError::Unreachable { .. }), "{text}");
        assert!(
            text.contains(&port.to_string()) && text.contains("redis-server"),
            "{text}"
        );
        let bad = Link::open("http://x", Duration::ZERO).err().unwrap();
        assert!(matches!(bad, BrokerError::Url { .. }), "{bad}");
    }
}
