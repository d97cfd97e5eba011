//! The actor's write of a finished episode into its run's stream, counted for the rate limiter
//! and taken out of the episodes in progress ([`crate::pace`]) in the same transaction.

use crate::error::BrokerError;
use crate::keys::RunKeys;
use crate::link::Link;

/// Sends actor `actor`'s encoded episode of `steps` steps to run `keys`, counts its steps (for
/// the rate limiter) and ends its report of the episode in progress, in one transaction.
pub fn send_episode(
    link: &mut Link,
    keys: &RunKeys,
    actor: u64,
    message: &[u8],
    steps: u64,
) -> Result<(), BrokerError> {
    link.call("sending an episode", |c| {
        redis::pipe()
            .atomic()
            .cmd("XADD")
            .arg(keys.episodes())
            .arg("*")
            .arg("e")
            .arg(message)
            .ignore()
            .incr(keys.sent_steps(), steps)
            .ignore()
            .hdel(keys.acting(), actor)
            .ignore()
            .query::<()>(c)
    })
}
