//! Ending a run early without losing it: the loops look at a [`StopRequest`] every agent step
//! (defined in `acting`, since actors and the broker's waits look at it too); once it is set
//! they stop at the next step, keep the episodes in progress in the replay (cut short there, as
//! a time limit cuts an episode: the last transition is not terminal, so nothing is
//! bootstrapped wrongly), write a checkpoint and return [`crate::train::TrainError::Stopped`].
//! `trainer train` sets it on SIGINT, SIGTERM and SIGHUP, so Ctrl-C, `kill`, `timeout` and a
//! closing terminal all leave a run that `--resume` continues from where it was.
//!
//! An evaluation in progress (on the learner's thread with `--actors 1`, beside training
//! otherwise) finishes first and is logged: at most `eval_episodes` episodes.

pub use acting::stop::StopRequest;
