//! Validated durations and rates for command-line flags and config values.
//!
//! A number a person types becomes a [`Seconds`] or a [`Hertz`] only when it is finite and in
//! the stated range, so nothing downstream can meet NaN, an infinity, a negative time or a
//! duration `std::time::Duration` cannot hold (`Duration::from_secs_f64` panics on those).
//! Every duration or rate flag of `runtime` and `trainer` parses through these types.

use std::fmt;
use std::str::FromStr;
use std::time::Duration;

/// The longest duration a flag may hold: one week.
pub const MAX_SECONDS: f64 = 7.0 * 24.0 * 3600.0;
/// The slowest control rate: one tick every 10 s.
pub const MIN_HERTZ: f64 = 0.1;
/// The fastest control rate: 100 kHz (a 10 µs period).
pub const MAX_HERTZ: f64 = 100_000.0;

/// Why a value was refused: what it was and the range it must be in.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{value} is not {want}")]
pub struct FlagError {
    /// The value as given.
    pub value: String,
    /// What it must be.
    pub want: String,
}

/// A duration: finite, in `[0, MAX_SECONDS]` (or `(0, MAX_SECONDS]` through
/// [`Seconds::positive`]).
#[derive(Debug, Clone, Copy, PartialEq, PartialOrd)]
pub struct Seconds(f64);

impl Seconds {
    /// `v` seconds, when `0 ≤ v ≤ MAX_SECONDS`.
    pub fn new(v: f64) -> Result<Seconds, FlagError> {
        if v.is_finite() && (0.0..=MAX_SECONDS).contains(&v) {
            Ok(Seconds(v))
        } else {
            Err(FlagError {
                value: v.to_string(),
                want: format!("a number of seconds from 0 to {MAX_SECONDS} (one week)"),
            })
        }
    }

    /// `v` seconds, when `0 < v ≤ MAX_SECONDS`.
    pub fn positive(v: f64) -> Result<Seconds, FlagError> {
        match Seconds::new(v) {
            Ok(s) if v > 0.0 => Ok(s),
            _ => Err(FlagError {
                value: v.to_string(),
                want: format!("a positive number of seconds, at most {MAX_SECONDS} (one week)"),
            }),
        }
    }

    /// Parses a flag that may be 0 (clap's `value_parser`).
    pub fn parse(s: &str) -> Result<Seconds, String> {
        parse_f64(s).and_then(|v| Seconds::new(v).map_err(|e| e.to_string()))
    }

    /// Parses a flag that must be above 0 (clap's `value_parser`).
    pub fn parse_positive(s: &str) -> Result<Seconds, String> {
        parse_f64(s).and_then(|v| Seconds::positive(v).map_err(|e| e.to_string()))
    }

    /// The number of seconds.
    pub fn get(self) -> f64 {
        self.0
    }

    /// As a `Duration` (always representable: the range is checked).
    pub fn duration(self) -> Duration {
        Duration::from_secs_f64(self.0)
    }
}

impl fmt::Display for Seconds {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} s", self.0)
    }
}

impl FromStr for Seconds {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Seconds::parse(s)
    }
}

/// A control rate: finite, in `[MIN_HERTZ, MAX_HERTZ]`.
#[derive(Debug, Clone, Copy, PartialEq, PartialOrd)]
pub struct Hertz(f64);

impl Hertz {
    /// `v` Hz, when in range.
    pub fn new(v: f64) -> Result<Hertz, FlagError> {
        if v.is_finite() && (MIN_HERTZ..=MAX_HERTZ).contains(&v) {
            Ok(Hertz(v))
        } else {
            Err(FlagError {
                value: v.to_string(),
                want: format!(
                    "a rate from {MIN_HERTZ} Hz (a tick every 10 s) to {MAX_HERTZ} Hz (10 µs)"
                ),
            })
        }
    }

    /// Parses a flag (clap's `value_parser`).
    pub fn parse(s: &str) -> Result<Hertz, String> {
        parse_f64(s).and_then(|v| Hertz::new(v).map_err(|e| e.to_string()))
    }

    /// The rate.
    pub fn get(self) -> f64 {
        self.0
    }

    /// The period between ticks.
    pub fn period(self) -> Duration {
        Duration::from_secs_f64(1.0 / self.0)
    }
}

impl FromStr for Hertz {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Hertz::parse(s)
    }
}

fn parse_f64(s: &str) -> Result<f64, String> {
    s.trim()
        .parse::<f64>()
        .map_err(|_| format!("`{s}` is not a number"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn durations_are_finite_and_in_range() {
        for bad in ["nan", "NaN", "inf", "-inf", "-1", "1e30", "1e300", "x", ""] {
            assert!(Seconds::parse(bad).is_err(), "{bad}");
        }
        assert_eq!(Seconds::parse("0").unwrap().duration(), Duration::ZERO);
        assert!(Seconds::parse_positive("0").is_err());
        assert_eq!(
            Seconds::parse_positive("2.5").unwrap().duration(),
            Duration::from_millis(2500)
        );
        let week = Seconds::parse(&MAX_SECONDS.to_string()).unwrap();
        assert_eq!(week.duration().as_secs(), 604_800);
        let e = Seconds::parse_positive("-1").unwrap_err();
        assert!(e.contains("positive") && e.contains("-1"), "{e}");
    }

    #[test]
    fn rates_are_finite_and_in_range() {
        for bad in ["nan", "inf", "0", "-5", "1e-300", "0.001", "1e6"] {
            assert!(Hertz::parse(bad).is_err(), "{bad}");
        }
        assert_eq!(
            Hertz::parse("500").unwrap().period(),
            Duration::from_millis(2)
        );
        assert!(Hertz::parse("0.1").is_ok() && Hertz::parse("100000").is_ok());
    }
}
