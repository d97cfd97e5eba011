//! Exploration-noise schedules written as strings, as DrQ-v2 writes them:
//! `0.2` (constant), `linear(init, final, duration)` and
//! `step_linear(init, final1, duration1, final2, duration2)`, evaluated on agent steps.

use std::fmt;
use std::str::FromStr;

/// A parsed schedule.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Schedule {
    /// The same value at every step.
    Constant(f64),
    /// From `init` to `final_value` linearly over `duration` steps, then constant.
    Linear {
        /// Value at step 0.
        init: f64,
        /// Value from step `duration` on.
        final_value: f64,
        /// Length of the ramp in agent steps.
        duration: f64,
    },
    /// Two linear ramps: `init → final1` over `duration1` steps, then `final1 → final2` over
    /// `duration2` further steps.
    StepLinear {
        /// Value at step 0.
        init: f64,
        /// Value at step `duration1`.
        final1: f64,
        /// Length of the first ramp.
        duration1: f64,
        /// Value from step `duration1 + duration2` on.
        final2: f64,
        /// Length of the second ramp.
        duration2: f64,
    },
}

/// Why a schedule string was rejected.
#[derive(Debug, thiserror::Error)]
#[error(
    "invalid schedule `{text}`: {reason}; write a number (`0.2`), `linear(1.0,0.1,100000)` \
     or `step_linear(1.0,0.1,100000,0.05,500000)`"
)]
pub struct ScheduleError {
    text: String,
    reason: String,
}

impl Schedule {
    /// The schedule's value at agent step `step`.
    pub fn value(&self, step: u64) -> f64 {
        let step = step as f64;
        let ramp = |from: f64, to: f64, t: f64, duration: f64| {
            let mix = if duration > 0.0 {
                (t / duration).clamp(0.0, 1.0)
            } else {
                1.0
            };
            (1.0 - mix) * from + mix * to
        };
        match *self {
            Schedule::Constant(v) => v,
            Schedule::Linear {
                init,
                final_value,
                duration,
            } => ramp(init, final_value, step, duration),
            Schedule::StepLinear {
                init,
                final1,
                duration1,
                final2,
                duration2,
            } => {
                if step <= duration1 {
                    ramp(init, final1, step, duration1)
                } else {
                    ramp(final1, final2, step - duration1, duration2)
                }
            }
        }
    }
}

fn parse_args(
    text: &str,
    name: &str,
    inner: &str,
    count: usize,
) -> Result<Vec<f64>, ScheduleError> {
    let err = |reason: String| ScheduleError {
        text: text.to_string(),
        reason,
    };
    let values: Vec<f64> = inner
        .split(',')
        .map(|part| {
            let part = part.trim();
            part.parse::<f64>()
                .map_err(|_| err(format!("`{part}` is not a number")))
        })
        .collect::<Result<_, _>>()?;
    if values.len() != count {
        return Err(err(format!(
            "{name} takes {count} arguments, got {}",
            values.len()
        )));
    }
    if let Some(bad) = values.iter().find(|v| !v.is_finite()) {
        return Err(err(format!("{bad} is not finite")));
    }
    Ok(values)
}

impl FromStr for Schedule {
    type Err = ScheduleError;

    fn from_str(text: &str) -> Result<Self, Self::Err> {
        let trimmed = text.trim();
        if let Ok(v) = trimmed.parse::<f64>() {
            if !v.is_finite() {
                return Err(ScheduleError {
                    text: text.to_string(),
                    reason: "the constant is not finite".into(),
                });
            }
            return Ok(Schedule::Constant(v));
        }
        let call = |name: &str| {
            trimmed
                .strip_prefix(name)
                .and_then(|rest| rest.trim_start().strip_prefix('('))
                .and_then(|rest| rest.strip_suffix(')'))
        };
        let check_duration = |d: f64| {
            if d < 0.0 {
                Err(ScheduleError {
                    text: text.to_string(),
                    reason: format!("duration {d} is negative"),
                })
            } else {
                Ok(d)
            }
        };
        // `step_linear` first: `linear` is its suffix, not its prefix, so order only matters for
        // clarity.
        if let Some(inner) = call("step_linear") {
            let v = parse_args(text, "step_linear", inner, 5)?;
            return Ok(Schedule::StepLinear {
                init: v[0],
                final1: v[1],
                duration1: check_duration(v[2])?,
                final2: v[3],
                duration2: check_duration(v[4])?,
            });
        }
        if let Some(inner) = call("linear") {
            let v = parse_args(text, "linear", inner, 3)?;
            return Ok(Schedule::Linear {
                init: v[0],
                final_value: v[1],
                duration: check_duration(v[2])?,
            });
        }
        Err(ScheduleError {
            text: text.to_string(),
            reason: "not a number, `linear(...)` or `step_linear(...)`".into(),
        })
    }
}

impl fmt::Display for Schedule {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Schedule::Constant(v) => write!(f, "{v}"),
            Schedule::Linear {
                init,
                final_value,
                duration,
            } => write!(f, "linear({init},{final_value},{duration})"),
            Schedule::StepLinear {
                init,
                final1,
                duration1,
                final2,
                duration2,
            } => write!(
                f,
                "step_linear({init},{final1},{duration1},{final2},{duration2})"
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-12
    }

    #[test]
    fn linear_ramps_then_holds() {
        let s: Schedule = "linear(1.0,0.1,100000)".parse().unwrap();
        assert!(close(s.value(0), 1.0));
        assert!(close(s.value(50_000), 0.55));
        assert!(close(s.value(25_000), 0.775));
        assert!(close(s.value(100_000), 0.1));
        assert!(close(s.value(5_000_000), 0.1));
    }

    #[test]
    fn constant_and_spaces() {
        assert_eq!("0.2".parse::<Schedule>().unwrap(), Schedule::Constant(0.2));
        let s: Schedule = " linear( 1 , 0.5 , 10 ) ".parse().unwrap();
        assert!(close(s.value(5), 0.75));
    }

    #[test]
    fn step_linear_has_two_ramps() {
        let s: Schedule = "step_linear(1.0,0.5,100,0.1,200)".parse().unwrap();
        assert!(close(s.value(50), 0.75));
        assert!(close(s.value(100), 0.5));
        assert!(close(s.value(200), 0.3));
        assert!(close(s.value(10_000), 0.1));
    }

    #[test]
    fn display_round_trips() {
        for text in [
            "0.3",
            "linear(1,0.1,500000)",
            "step_linear(1,0.5,10,0.1,20)",
        ] {
            let s: Schedule = text.parse().unwrap();
            assert_eq!(s.to_string().parse::<Schedule>().unwrap(), s);
        }
    }

    #[test]
    fn bad_strings_are_rejected_with_the_reason() {
        for (text, needle) in [
            ("linear(1,0.1)", "takes 3 arguments"),
            ("linear(1,x,10)", "`x` is not a number"),
            ("cosine(1,0,10)", "not a number"),
            ("linear(1,0.1,-5)", "negative"),
            ("nan", "not finite"),
        ] {
            let err = text.parse::<Schedule>().unwrap_err().to_string();
            assert!(err.contains(needle), "{text}: {err}");
        }
    }
}
