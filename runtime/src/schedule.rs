//! Fixed-rate scheduling by absolute deadline.
//!
//! Tick `k` is due at `start + k·period`. Deadlines come from the grid, never from "now +
//! period", so a late wake-up does not shift every later tick (no drift). The scheduler
//! sleeps until a little before the deadline (the OS timer is coarse and may oversleep)
//! and spins the rest of the way, which keeps the wake-up jitter to the spin loop's
//! granularity.
//!
//! When a tick's work overruns its period, the next tick starts at once (late) and every
//! grid deadline that passed meanwhile is skipped and counted; the schedule never runs
//! ticks back to back to catch up (no burst), which for a controller would mean acting on
//! a stale plan several times in a row.
//!
//! Time is read through the [`Clock`] trait so the policy can be tested deterministically
//! with a simulated clock.

use std::time::{Duration, Instant};

/// Where the scheduler reads the time and how it waits.
pub trait Clock {
    /// Time elapsed since this clock's fixed origin.
    fn now(&mut self) -> Duration;
    /// Sleeps for about `d`; may return late, never meaningfully early.
    fn sleep(&mut self, d: Duration);
    /// Called on each turn of the final spin loop.
    fn spin_hint(&mut self) {
        std::hint::spin_loop();
    }
}

/// The real monotonic clock ([`Instant`]) with [`std::thread::sleep`].
#[derive(Debug, Clone, Copy)]
pub struct MonotonicClock {
    origin: Instant,
}

impl MonotonicClock {
    /// A clock whose origin is now.
    pub fn new() -> Self {
        MonotonicClock {
            origin: Instant::now(),
        }
    }
}

impl Default for MonotonicClock {
    fn default() -> Self {
        Self::new()
    }
}

impl Clock for MonotonicClock {
    fn now(&mut self) -> Duration {
        self.origin.elapsed()
    }
    fn sleep(&mut self, d: Duration) {
        std::thread::sleep(d);
    }
}

/// What [`FixedRateScheduler::wait_next`] reports about the tick it released.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Tick {
    /// Grid index: the tick stands for the deadline `start + index·period`.
    pub index: u64,
    /// The tick's deadline, on the clock's time line.
    pub deadline: Duration,
    /// When `wait_next` returned.
    pub released: Duration,
    /// `released − deadline`: the wake-up jitter of an on-time tick, the lateness of an
    /// overrun one.
    pub lateness: Duration,
    /// True when the previous tick's work ran past this tick's deadline.
    pub overrun: bool,
    /// Grid deadlines passed over without a tick because of that overrun.
    pub skipped: u64,
}

/// Releases ticks at `start + k·period`; see the [module docs](self).
#[derive(Debug)]
pub struct FixedRateScheduler<C: Clock> {
    clock: C,
    period: Duration,
    spin: Duration,
    start: Duration,
    index: u64,
    overruns: u64,
    skipped: u64,
}

/// Default spin margin: the part of the wait done by spinning instead of sleeping. Linux
/// wakes a sleeping thread within ~50–100 µs with default timer slack.
pub const DEFAULT_SPIN: Duration = Duration::from_micros(200);

impl<C: Clock> FixedRateScheduler<C> {
    /// A schedule whose tick 0 is due now. `spin` is how long before each deadline the
    /// scheduler stops sleeping and starts spinning.
    ///
    /// A zero `period` means "as fast as possible": every tick is due at once.
    pub fn new(mut clock: C, period: Duration, spin: Duration) -> Self {
        let start = clock.now();
        FixedRateScheduler {
            clock,
            period,
            spin,
            start,
            index: 0,
            overruns: 0,
            skipped: 0,
        }
    }

    /// Re-anchors the grid: the next tick is due one period from now. For a pause that is
    /// not part of the control (a reset between episodes, writing a recording), so it is
    /// neither counted as an overrun nor made up for. The counters are kept.
    pub fn restart(&mut self) {
        self.start = self.clock.now();
        self.index = 0;
    }

    /// The period between deadlines.
    pub fn period(&self) -> Duration {
        self.period
    }

    /// The time tick 0 was due.
    pub fn start(&self) -> Duration {
        self.start
    }

    /// Ticks whose deadline passed before the previous tick's work was done.
    pub fn overruns(&self) -> u64 {
        self.overruns
    }

    /// Grid deadlines skipped in total (no tick was released for them).
    pub fn skipped(&self) -> u64 {
        self.skipped
    }

    /// The clock (e.g. to time stages on the same time line).
    pub fn clock(&mut self) -> &mut C {
        &mut self.clock
    }

    fn deadline(&self, index: u64) -> Duration {
        // u32 periods-count saturates long before a control loop could reach it; the
        // multiplication is done in u128 nanoseconds to stay exact.
        let nanos = self.period.as_nanos() * u128::from(index);
        self.start + Duration::from_nanos(u64::try_from(nanos).unwrap_or(u64::MAX))
    }

    /// Waits for the next tick and returns it.
    ///
    /// Called once per loop iteration after the work of the current tick. If the next
    /// deadline is still ahead, sleeps then spins until it; if it has passed, returns at
    /// once with `overrun` set and realigns to the grid so the following deadline is in
    /// the future.
    pub fn wait_next(&mut self) -> Tick {
        let next = self.index + 1;
        let now = self.clock.now();
        if self.period.is_zero() {
            self.index = next;
            return Tick {
                index: next,
                deadline: now,
                released: now,
                lateness: Duration::ZERO,
                overrun: false,
                skipped: 0,
            };
        }
        let deadline = self.deadline(next);
        if now <= deadline {
            if let Some(ahead) = deadline.checked_sub(now) {
                if ahead > self.spin {
                    self.clock.sleep(ahead - self.spin);
                }
            }
            let mut released = self.clock.now();
            while released < deadline {
                self.clock.spin_hint();
                released = self.clock.now();
            }
            self.index = next;
            return Tick {
                index: next,
                deadline,
                released,
                lateness: released - deadline,
                overrun: false,
                skipped: 0,
            };
        }
        // Overrun: stand in for the latest grid deadline that has passed, and skip the
        // ones between; the next deadline (latest + 1) is then in the future.
        let since_start = now - self.start;
        let latest =
            u64::try_from(since_start.as_nanos() / self.period.as_nanos()).unwrap_or(u64::MAX);
        let skipped = latest - next;
        self.index = latest;
        self.overruns += 1;
        self.skipped += skipped;
        let deadline = self.deadline(latest);
        Tick {
            index: latest,
            deadline,
            released: now,
            lateness: now - deadline,
            overrun: true,
            skipped,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A simulated clock: time moves only when the code under test sleeps or spins, or
    /// when the test says work took some time. Sleeps oversleep by a fixed amount, like a
    /// coarse OS timer.
    #[derive(Debug)]
    struct SimClock {
        now: Duration,
        oversleep: Duration,
        spin_step: Duration,
        sleeps: u32,
    }

    impl SimClock {
        fn new(oversleep_us: u64) -> Self {
            SimClock {
                now: Duration::from_millis(5),
                oversleep: Duration::from_micros(oversleep_us),
                spin_step: Duration::from_micros(1),
                sleeps: 0,
            }
        }
    }

    impl Clock for SimClock {
        fn now(&mut self) -> Duration {
            self.now
        }
        fn sleep(&mut self, d: Duration) {
            self.sleeps += 1;
            self.now += d + self.oversleep;
        }
        fn spin_hint(&mut self) {
            self.now += self.spin_step;
        }
    }

    const MS: Duration = Duration::from_millis(1);

    fn scheduler(oversleep_us: u64) -> FixedRateScheduler<SimClock> {
        FixedRateScheduler::new(
            SimClock::new(oversleep_us),
            10 * MS,
            Duration::from_micros(300),
        )
    }

    fn work(s: &mut FixedRateScheduler<SimClock>, d: Duration) {
        s.clock().now += d;
    }

    #[test]
    fn on_time_ticks_land_on_the_grid_without_drift() {
        let mut s = scheduler(100);
        let start = s.start();
        for k in 1..=50u64 {
            work(&mut s, 3 * MS);
            let t = s.wait_next();
            assert_eq!(t.index, k);
            assert_eq!(t.deadline, start + 10 * MS * k as u32);
            assert!(!t.overrun);
            // Released at the deadline, spun to within one spin step: the oversleep was
            // absorbed by the spin margin and nothing accumulates over 50 ticks.
            assert!(
                t.released >= t.deadline && t.lateness <= Duration::from_micros(1),
                "{t:?}"
            );
        }
        assert_eq!(s.overruns(), 0);
    }

    #[test]
    fn restart_moves_the_grid_without_counting_the_pause() {
        let mut s = scheduler(0);
        work(&mut s, 3 * MS);
        assert!(!s.wait_next().overrun);
        // A 95 ms pause between episodes, then a restart: no overrun, no skipped deadline,
        // and the next tick is due one period after the restart.
        work(&mut s, 95 * MS);
        s.restart();
        let anchor = s.start();
        work(&mut s, 3 * MS);
        let t = s.wait_next();
        assert!(!t.overrun, "{t:?}");
        assert_eq!(t.deadline, anchor + 10 * MS);
        assert_eq!((s.overruns(), s.skipped()), (0, 0));
    }

    #[test]
    fn it_sleeps_then_spins() {
        let mut s = scheduler(100);
        work(&mut s, 2 * MS);
        let t = s.wait_next();
        assert_eq!(s.clock.sleeps, 1, "one sleep for the bulk of the wait");
        // Slept until 300 µs before the deadline (+100 µs oversleep), spun the last 200 µs.
        assert_eq!(t.lateness, Duration::ZERO);
    }

    #[test]
    fn an_oversleep_larger_than_the_spin_margin_shows_as_jitter_not_drift() {
        let mut s = scheduler(500);
        let start = s.start();
        work(&mut s, MS);
        let t1 = s.wait_next();
        assert_eq!(t1.lateness, Duration::from_micros(200));
        work(&mut s, MS);
        let t2 = s.wait_next();
        assert_eq!(
            t2.deadline,
            start + 20 * MS,
            "the next deadline is still on the grid"
        );
        assert_eq!(t2.lateness, Duration::from_micros(200));
    }

    #[test]
    fn an_overrun_skips_missed_deadlines_and_never_bursts() {
        let mut s = scheduler(0);
        let start = s.start();
        work(&mut s, 4 * MS);
        assert_eq!(s.wait_next().index, 1); // due at 10 ms

        // Tick 1's work takes 35 ms: deadlines 20, 30 and 40 ms pass meanwhile.
        work(&mut s, 35 * MS);
        let late = s.wait_next();
        assert!(late.overrun);
        assert_eq!(
            late.index, 4,
            "stands in for the latest passed deadline (40 ms)"
        );
        assert_eq!(late.skipped, 2, "20 and 30 ms got no tick");
        assert_eq!(late.released, start + 45 * MS, "released at once, no sleep");
        assert_eq!(late.lateness, 5 * MS);

        // The next tick waits for the 50 ms deadline: no catching up.
        work(&mut s, MS);
        let next = s.wait_next();
        assert!(!next.overrun);
        assert_eq!(next.index, 5);
        assert_eq!(next.deadline, start + 50 * MS);
        assert_eq!(s.overruns(), 1);
        assert_eq!(s.skipped(), 2);
    }

    #[test]
    fn a_small_overrun_runs_late_once_then_returns_to_the_grid() {
        let mut s = scheduler(0);
        let start = s.start();
        work(&mut s, 11 * MS); // tick 0 ran past the 10 ms deadline
        let t = s.wait_next();
        assert!(t.overrun);
        assert_eq!((t.index, t.skipped), (1, 0));
        assert_eq!(t.lateness, MS);
        work(&mut s, MS);
        let t = s.wait_next();
        assert_eq!(t.deadline, start + 20 * MS);
        assert!(!t.overrun);
    }

    #[test]
    fn released_ticks_never_outnumber_the_grid_under_any_load() {
        // Work durations cycle through fast, slow and very slow ticks. However the load
        // falls, ticks released by time T never exceed T / period + 1, and consecutive
        // releases are never closer than the period unless the first one was late.
        let mut s = scheduler(50);
        let start = s.start();
        let loads_ms = [1u32, 25, 3, 9, 47, 2, 11, 0, 30, 5];
        let mut last: Option<Tick> = None;
        for i in 0..500 {
            work(&mut s, MS * loads_ms[i % loads_ms.len()]);
            let t = s.wait_next();
            let elapsed = t.released - start;
            let released_so_far = i as u128 + 2; // tick 0 plus this one
            assert!(released_so_far <= elapsed.as_nanos() / (10 * MS).as_nanos() + 1);
            if let Some(prev) = last {
                assert!(t.index > prev.index);
                if !prev.overrun {
                    assert!(t.released - prev.released >= 10 * MS - Duration::from_micros(1));
                }
            }
            last = Some(t);
        }
    }

    #[test]
    fn a_zero_period_runs_as_fast_as_possible() {
        let mut s = FixedRateScheduler::new(SimClock::new(0), Duration::ZERO, DEFAULT_SPIN);
        work(&mut s, MS);
        let t = s.wait_next();
        assert_eq!(s.clock.sleeps, 0);
        assert!(!t.overrun);
        assert_eq!(t.index, 1);
    }
}
