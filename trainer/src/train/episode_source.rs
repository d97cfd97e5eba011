//! Where the distributed learner's episodes come from: its actor threads (a channel) and remote
//! actors (the broker's stream, `distributed::Remote`). Either source hands the learner the
//! episodes finished since it last asked, already in the replay, and says how many steps it has
//! acted that are not in the replay yet (the update-to-data ratio counts them); the learner logs
//! them all the same way ([`take_episodes`]).

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::Receiver;

use crate::broker::pace::InFlight;
use crate::rng::Rng;
use crate::train::error::TrainError;
use crate::train::session::Session;

/// A finished episode, in the replay, to log.
pub struct Arrival {
    /// Its return.
    pub episode_return: f64,
    /// Its agent steps.
    pub length: u64,
    /// Wall seconds it took to act.
    pub seconds: f64,
    /// Who acted it, as train.csv's `actor` column names it (`local-0`, `remote-3`).
    pub actor: String,
    /// A local actor's random stream after it (checkpointed so a resumed actor goes on).
    pub rng: Option<(usize, Rng)>,
    /// The run's step count when it was taken in (its train.csv row's step; set by the source).
    pub taken_at: u64,
}

/// A source of episodes for the learner (see the module docs).
pub trait EpisodeSource {
    /// The episodes finished since the last call, each in the replay by now; a source that
    /// inserts them itself adds their steps to `steps`, the run's count of steps taken in.
    fn take(&mut self, s: &mut Session, steps: &AtomicU64) -> Result<Vec<Arrival>, TrainError>;

    /// Steps acted and not yet in the replay, as last read.
    fn in_flight(&self) -> InFlight;
}

/// What a local actor thread tells the learner.
pub enum ActorMessage {
    /// An episode it finished and put into the replay (with its random stream after it).
    Episode(Arrival),
    /// It failed: its index and the error.
    Failed(usize, String),
}

/// The actor threads' episodes: they insert them into the replay and count their steps as they
/// start them, so nothing is ever in flight between them and the learner.
pub struct LocalEpisodes {
    rx: Receiver<ActorMessage>,
}

impl LocalEpisodes {
    /// The learner's end of the actor threads' channel.
    pub fn new(rx: Receiver<ActorMessage>) -> Self {
        LocalEpisodes { rx }
    }
}

impl EpisodeSource for LocalEpisodes {
    fn take(&mut self, _: &mut Session, steps: &AtomicU64) -> Result<Vec<Arrival>, TrainError> {
        let mut arrived = Vec::new();
        while let Ok(message) = self.rx.try_recv() {
            match message {
                ActorMessage::Episode(a) => arrived.push(Arrival {
                    taken_at: steps.load(Ordering::Relaxed),
                    ..a
                }),
                ActorMessage::Failed(actor, message) => {
                    return Err(TrainError::Actor { actor, message })
                }
            }
        }
        Ok(arrived)
    }

    fn in_flight(&self) -> InFlight {
        InFlight::default()
    }
}

/// Takes what `source` has and logs each episode (train.csv, the actors' random streams), each
/// at the step count it was taken in at.
pub fn take_episodes(
    s: &mut Session,
    source: &mut dyn EpisodeSource,
    steps: &AtomicU64,
) -> Result<(), TrainError> {
    for a in source.take(s, steps)? {
        s.set_steps(a.taken_at);
        if let Some((actor, rng)) = a.rng {
            s.set_actor_rng(actor, rng);
        }
        let frames = a.length * s.config().action_repeat as u64;
        let fps = frames as f64 / a.seconds.max(1e-9);
        s.log_episode(a.episode_return, a.length, fps, &a.actor)?;
    }
    Ok(())
}
