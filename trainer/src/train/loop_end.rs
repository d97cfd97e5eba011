//! How a training loop ended, and the one place where its last checkpoint is written. Each loop
//! (`sync_loop`, `distributed`) does its own last work first — the final evaluation, joining its
//! actors, the evaluation in flight — and then hands a [`LoopEnd`] to [`LoopEnd::checkpoint`],
//! which keeps the episodes a stop cut short, checkpoints once and maps the end to the run's
//! result.

use crate::replay::Episode;
use crate::train::error::TrainError;
use crate::train::session::Session;

/// How a loop ended.
pub(crate) enum LoopEnd {
    /// The run reached its frames.
    Finished,
    /// A stop request ended it ([`crate::train::stop`]). `cut`: the episodes in progress, which
    /// go into the replay cut short (so the replay holds every step the counters count; a cut
    /// episode is not logged: its return is not an episode's). `broker`: remote actors wait for
    /// the resumed learner (the error says so).
    Stopped { cut: Vec<Episode>, broker: bool },
    /// A failure that left the learner and the replay of whole episodes intact (the broker
    /// stayed unreachable, an evaluation or an actor's env failed): kept with a checkpoint, and
    /// the error names where to resume.
    Kept(TrainError),
}

impl LoopEnd {
    /// Writes the run's last checkpoint and returns the run's result: `Ok` for a finished run,
    /// [`TrainError::Stopped`] for a stop, the failure's resumable form for a kept one.
    pub(crate) fn checkpoint(self, s: &mut Session) -> Result<(), TrainError> {
        match self {
            LoopEnd::Finished => s.checkpoint(),
            LoopEnd::Stopped { cut, broker } => {
                {
                    let mut replay = s.replay().write()?;
                    for episode in cut.iter().filter(|e| !e.is_empty()) {
                        replay.add_episode(episode)?;
                    }
                }
                s.checkpoint()?;
                Err(TrainError::Stopped {
                    frame: s.frame(),
                    dir: s.dir().to_path_buf(),
                    broker,
                })
            }
            LoopEnd::Kept(failure) => Err(checkpoint_and_stop(s, failure)),
        }
    }
}

/// The error a run ends with after `failure` left the learner and the replay intact: the
/// checkpoint is written first, and the error names where to resume (or, if the checkpoint
/// failed too, says both).
fn checkpoint_and_stop(s: &mut Session, failure: TrainError) -> TrainError {
    let saved = s.checkpoint();
    let (frame, dir) = (s.frame(), s.dir().to_path_buf());
    match (failure, saved) {
        (TrainError::Broker(e), Ok(())) => TrainError::BrokerStopped {
            message: e.to_string(),
            frame,
            dir,
        },
        (TrainError::Broker(e), Err(c)) => {
            s.progress().note(&format!("{e}"));
            c
        }
        (TrainError::Evaluation(message), Ok(())) => TrainError::EvaluationStopped {
            message,
            frame,
            dir,
        },
        (TrainError::Evaluation(message), Err(e)) => TrainError::Evaluation(format!(
            "{message}; the checkpoint after it failed too: {e}"
        )),
        (TrainError::Actor { actor, message }, Ok(())) => TrainError::ActorStopped {
            actor,
            message,
            frame,
            dir,
        },
        (TrainError::Actor { actor, message }, Err(e)) => TrainError::Actor {
            actor,
            message: format!("{message}; the checkpoint after it failed too: {e}"),
        },
        // Other failures are not kept from: the loops keep only the three above.
        (other, _) => other,
    }
}
