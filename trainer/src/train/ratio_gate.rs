//! DrQ-v2's update-to-data ratio over many actors, as Reverb's rate limiter holds D4PG's
//! samples per insert: one update per `every` agent steps, counted over all actors from the
//! step at which updates became possible (the seed steps' end, or after a resume the replay's
//! refill), so nothing is owed in a burst; the actors may run `slack` steps beyond it. Before
//! updates can start, actors may take only the steps the first update needs.

/// What the learner does at one turn of its loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Turn {
    /// Steps the actors may start in all (the bound to publish).
    pub allowed: u64,
    /// An update is owed now.
    pub update: bool,
}

/// The ratio's state.
#[derive(Debug, Clone)]
pub struct RatioGate {
    every: u64,
    slack: u64,
    seed_steps: u64,
    /// Steps the replay must hold before the first update (the seed steps, at least one
    /// n-step window).
    needed: u64,
    ready_since: Option<u64>,
    updates: u64,
}

impl RatioGate {
    /// One update per `every` steps after `seed_steps` (and at least `needed` steps in the
    /// replay), actors up to `slack` steps ahead.
    pub fn new(every: u64, slack: u64, seed_steps: u64, needed: u64) -> Self {
        RatioGate {
            every: every.max(1),
            slack,
            seed_steps,
            needed: needed.max(seed_steps),
            ready_since: None,
            updates: 0,
        }
    }

    /// The turn at `steps` taken by the actors, `pending` of them in episodes still being acted
    /// that the learner counts (remote ones: [`crate::broker::pace`]; they reach the replay
    /// when their episodes end), with `replay_steps()` in the replay (read only until updates
    /// have started).
    pub fn turn(&mut self, steps: u64, pending: u64, replay_steps: impl FnOnce() -> u64) -> Turn {
        let start = match self.ready_since {
            Some(start) => start,
            None => {
                let in_replay = replay_steps();
                if steps >= self.seed_steps && in_replay >= self.needed {
                    self.ready_since = Some(steps);
                    steps
                } else {
                    // Only the steps the first update needs; more would run ahead of the ratio.
                    // (Local actors' steps in progress are not counted as pending: the bound
                    // must let them finish their episodes, which start none beyond it.)
                    let more = self.needed.saturating_sub(in_replay + pending);
                    return Turn {
                        allowed: self.seed_steps.max(steps + more) + self.slack,
                        update: false,
                    };
                }
            }
        };
        // One update per `every` steps from `start`, the first at `start` itself.
        let owed = (steps.saturating_sub(start)) / self.every + 1;
        Turn {
            allowed: self.allowed_after(start),
            update: self.updates < owed,
        }
    }

    /// Whether updates have started (the seed phase is over).
    pub fn started(&self) -> bool {
        self.ready_since.is_some()
    }

    /// Counts an update; returns the actors' new bound.
    pub fn updated(&mut self) -> u64 {
        self.updates += 1;
        self.allowed_after(self.ready_since.unwrap_or(0))
    }

    fn allowed_after(&self, start: u64) -> u64 {
        start + (self.updates + 1) * self.every + self.slack
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_seed_phase_allows_only_what_the_first_update_needs() {
        let mut gate = RatioGate::new(2, 4, 100, 100);
        assert_eq!(
            gate.turn(0, 0, || 0),
            Turn {
                allowed: 104,
                update: false
            }
        );
        // A resumed run whose replay lacks 30 steps: 30 more, plus the slack.
        assert_eq!(gate.turn(150, 0, || 70).allowed, 184);
        // Remote episodes in progress will bring 20 of them: 10 more.
        assert_eq!(gate.turn(150, 20, || 70).allowed, 164);
        assert!(!gate.started());
    }

    #[test]
    fn one_update_per_every_steps_from_the_start_and_never_a_burst() {
        let (every, slack) = (2, 4);
        let mut gate = RatioGate::new(every, slack, 100, 100);
        // Ready at step 120 (the actors ran the slack beyond the seed steps).
        let t = gate.turn(120, 0, || 120);
        assert!(t.update && gate.started());
        assert_eq!(t.allowed, 120 + every + slack);
        assert_eq!(gate.updated(), 120 + 2 * every + slack);
        // Not owed again until `every` more steps.
        assert!(!gate.turn(121, 0, || unreachable!()).update);
        assert!(gate.turn(122, 0, || unreachable!()).update);
        gate.updated();
        // Far ahead (a remote episode arrived whole): one update per turn, each lifting the
        // bound by `every`, never more.
        let t = gate.turn(400, 0, || unreachable!());
        assert!(t.update);
        assert_eq!(gate.updated(), 120 + 4 * every + slack);
        let mut updates = 3;
        while gate.turn(400, 0, || unreachable!()).update {
            gate.updated();
            updates += 1;
        }
        assert_eq!(updates, (400 - 120) / every + 1);
    }
}
