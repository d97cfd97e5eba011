//! The actor's one write to a run: a finished episode into its stream, counted for the rate
//! limiter in the same transaction.

use crate::error::BrokerError;
use crate::keys::RunKeys;
use crate::link::Link;

/// Sends an encoded episode of `steps` steps to run `keys` and counts its steps (for the rate
/// limiter), in one transaction.
pub fn send_episode(
    link: &mut Link,
    keys: &RunKeys,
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
            .query::<()>(c)
    })
}
