//! A property test of a command-line surface: every flag that takes a value, given the values
//! that break programs (NaN, ±inf, 0, −1, 1e300, u64::MAX, and seeded random numbers), exits
//! 0 or with a clear error — never a panic, an abort, a crash or a hang.
//!
//! The flags come from the command's own `--help` (every `--name <VALUE>` line), so a flag
//! added later is probed without touching the test. Each case runs the real binary with a
//! time limit and a memory limit (`RLIMIT_AS`, so a runaway allocation aborts the case
//! instead of exhausting the machine); a case is a finding when the process is killed by a
//! signal (an abort, a crash, or the time limit), exits with Rust's panic status 101 or prints
//! `panicked`, or fails without a word on stderr.

use rand::{Rng, SeedableRng};
use std::io::Read;
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// The values every flag is given.
pub const EXTREME_VALUES: [&str; 8] = [
    "NaN",
    "inf",
    "-inf",
    "0",
    "-1",
    "1e300",
    "18446744073709551615",
    "-9223372036854775808",
];

/// One subcommand to probe.
#[derive(Debug, Clone)]
pub struct CliTarget {
    /// The binary.
    pub bin: PathBuf,
    /// Arguments naming the subcommand (`["run"]`; empty for a binary without subcommands).
    pub subcommand: Vec<String>,
    /// Arguments that make a valid, short invocation (required flags, `--fast`, an output
    /// folder in a scratch directory): each case overrides one flag of them or adds it.
    pub base: Vec<String>,
    /// Flags not to probe, with the reason (e.g. one that starts a server).
    pub skip: Vec<(String, String)>,
    /// Environment for the binary.
    pub env: Vec<(String, String)>,
    /// Working directory of each case (a scratch folder: a flag given a number as a path
    /// writes a file of that name).
    pub cwd: Option<PathBuf>,
}

/// How a case ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CaseEnd {
    /// Exit status 0.
    Ok,
    /// Non-zero exit with a message on stderr (the message's first line).
    Refused(String),
    /// A finding: what happened, and the tail of stderr.
    Broken(String),
}

/// One probed case.
#[derive(Debug, Clone)]
pub struct Case {
    /// The arguments after the binary, as run.
    pub args: Vec<String>,
    /// How it ended.
    pub end: CaseEnd,
    /// How long it ran.
    pub elapsed: Duration,
}

/// Limits of one case.
#[derive(Debug, Clone, Copy)]
pub struct CaseLimits {
    /// Wall time before the case is killed and counted as a hang.
    pub timeout: Duration,
    /// Address-space limit of the child, bytes.
    pub address_space: u64,
}

impl Default for CaseLimits {
    fn default() -> Self {
        CaseLimits {
            timeout: Duration::from_secs(60),
            address_space: 16 << 30,
        }
    }
}

/// The flags of `target` that take a value, from its `--help` (`--name <VALUE>`), in order.
pub fn value_flags(target: &CliTarget) -> Result<Vec<String>, String> {
    let out = Command::new(&target.bin)
        .args(&target.subcommand)
        .arg("--help")
        .envs(target.env.iter().map(|(k, v)| (k, v)))
        .output()
        .map_err(|e| format!("running {} --help: {e}", target.bin.display()))?;
    if !out.status.success() {
        return Err(format!(
            "{} {} --help failed: {}",
            target.bin.display(),
            target.subcommand.join(" "),
            String::from_utf8_lossy(&out.stderr)
        ));
    }
    let help = String::from_utf8_lossy(&out.stdout);
    let mut flags = Vec::new();
    for line in help.lines() {
        // clap: "  -x, --name <VALUE>  text" or "      --name <VALUE>  text".
        let Some(at) = line.find("--") else { continue };
        let rest = &line[at..];
        let Some((name, after)) = rest.split_once(' ') else {
            continue;
        };
        if after.starts_with('<') && !flags.iter().any(|f| f == name) {
            flags.push(name.to_string());
        }
    }
    Ok(flags)
}

/// The values a flag is given: [`EXTREME_VALUES`] and `random` seeded numbers of random sign,
/// form (integer or not) and magnitude, either huge (≥ 1e7) or tiny (≤ 1e-3): values no flag
/// means as a plausible amount of work, so a case that accepts one must still end quickly.
pub fn values(seed: u64, random: usize) -> Vec<String> {
    let mut rng = rand::rngs::SmallRng::seed_from_u64(seed);
    let mut v: Vec<String> = EXTREME_VALUES.iter().map(|s| s.to_string()).collect();
    for _ in 0..random {
        let exp: i32 = if rng.gen_bool(0.7) {
            rng.gen_range(7..40)
        } else {
            rng.gen_range(-12..-3)
        };
        let mantissa: f64 = rng.gen_range(1.0..10.0);
        let sign = if rng.gen_bool(0.3) { "-" } else { "" };
        v.push(if rng.gen_bool(0.5) && exp >= 0 {
            format!("{sign}{}", (mantissa * 10f64.powi(exp.min(18))) as u64)
        } else {
            format!("{sign}{mantissa:.3}e{exp}")
        });
    }
    v
}

/// `base` with `flag` set to `value` (replacing the flag's value in `base` if it is there).
fn with_flag(base: &[String], flag: &str, value: &str) -> Vec<String> {
    let mut args = Vec::with_capacity(base.len() + 1);
    let mut i = 0;
    while i < base.len() {
        if base[i] == flag {
            i += 2;
            continue;
        }
        if base[i].starts_with(&format!("{flag}=")) {
            i += 1;
            continue;
        }
        args.push(base[i].clone());
        i += 1;
    }
    // `--flag=value`, so that `-1` is read as the flag's value, not as another flag.
    args.push(format!("{flag}={value}"));
    args
}

/// Runs one case.
pub fn run_case(target: &CliTarget, args: &[String], limits: CaseLimits) -> Case {
    let started = Instant::now();
    let mut cmd = Command::new(&target.bin);
    if let Some(dir) = &target.cwd {
        cmd.current_dir(dir);
    }
    cmd.args(&target.subcommand)
        .args(args)
        .envs(target.env.iter().map(|(k, v)| (k, v)))
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    let limit = limits.address_space;
    // SAFETY: the closure runs in the forked child before exec and only calls setrlimit and
    // setpgid, which are async-signal-safe.
    unsafe {
        cmd.pre_exec(move || {
            let rl = libc::rlimit {
                rlim_cur: limit,
                rlim_max: limit,
            };
            libc::setrlimit(libc::RLIMIT_AS, &rl);
            // Its own process group, so a hang is killed with its children.
            libc::setpgid(0, 0);
            Ok(())
        });
    }
    let all: Vec<String> = target.subcommand.iter().chain(args).cloned().collect();
    let mut child = match cmd.spawn() {
        Ok(c) => c,
        Err(e) => {
            return Case {
                args: all,
                end: CaseEnd::Broken(format!("could not start: {e}")),
                elapsed: started.elapsed(),
            }
        }
    };
    // stderr is read on a thread so a chatty child cannot block on a full pipe.
    let mut stderr = child.stderr.take().expect("piped");
    let reader = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = stderr.read_to_string(&mut s);
        s
    });
    let status = loop {
        match child.try_wait() {
            Ok(Some(status)) => break Some(status),
            Ok(None) if started.elapsed() > limits.timeout => {
                // SAFETY: kill(2) of the child's own process group (set before exec).
                unsafe { libc::kill(-(child.id() as i32), libc::SIGKILL) };
                let _ = child.wait();
                break None;
            }
            Ok(None) => std::thread::sleep(Duration::from_millis(10)),
            Err(_) => break None,
        }
    };
    let err = reader.join().unwrap_or_default();
    let tail: String = {
        let lines: Vec<&str> = err.lines().collect();
        lines[lines.len().saturating_sub(6)..].join("\n")
    };
    let end = match status {
        None => CaseEnd::Broken(format!(
            "did not finish within {:?} (a hang?)\n{tail}",
            limits.timeout
        )),
        Some(s) if s.signal().is_some() => CaseEnd::Broken(format!(
            "killed by signal {} (abort or crash)\n{tail}",
            s.signal().unwrap_or(0)
        )),
        Some(_) if err.contains("panicked") => CaseEnd::Broken(format!("panicked\n{tail}")),
        Some(s) if s.code() == Some(101) => CaseEnd::Broken(format!("exit 101 (panic)\n{tail}")),
        Some(s) if s.success() => CaseEnd::Ok,
        Some(s) if err.trim().is_empty() => {
            CaseEnd::Broken(format!("exit {:?} with nothing on stderr", s.code()))
        }
        Some(_) => CaseEnd::Refused(
            err.lines()
                .find(|l| !l.trim().is_empty())
                .unwrap_or("")
                .to_string(),
        ),
    };
    Case {
        args: all,
        end,
        elapsed: started.elapsed(),
    }
}

/// Probes every value flag of `target` with `values` on `workers` threads, returning every
/// case in flag and value order.
pub fn probe(
    target: &CliTarget,
    values: &[String],
    limits: CaseLimits,
    workers: usize,
) -> Result<Vec<Case>, String> {
    let flags = value_flags(target)?;
    let jobs: Vec<Vec<String>> = flags
        .iter()
        .filter(|f| !target.skip.iter().any(|(s, _)| s == *f))
        .flat_map(|flag| values.iter().map(|v| with_flag(&target.base, flag, v)))
        .collect();
    Ok(run_cases(target, &jobs, limits, workers))
}

/// `base` with `--set KEY=VALUE` added for every key and value: the probe of a configuration
/// whose values are set by one repeated flag (`trainer --set`), which `--help` cannot list.
pub fn set_cases(
    base: &[String],
    set_flag: &str,
    keys: &[String],
    values: &[String],
) -> Vec<Vec<String>> {
    keys.iter()
        .flat_map(|k| {
            values.iter().map(move |v| {
                let mut args = base.to_vec();
                args.push(set_flag.to_string());
                args.push(format!("{k}={v}"));
                args
            })
        })
        .collect()
}

/// Runs each argument list of `jobs` (after `target`'s subcommand) on `workers` threads,
/// returning the cases in `jobs`' order.
pub fn run_cases(
    target: &CliTarget,
    jobs: &[Vec<String>],
    limits: CaseLimits,
    workers: usize,
) -> Vec<Case> {
    let next = std::sync::atomic::AtomicUsize::new(0);
    let mut cases: Vec<(usize, Case)> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..workers.max(1))
            .map(|_| {
                s.spawn(|| {
                    let mut done = Vec::new();
                    loop {
                        let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        let Some(args) = jobs.get(i) else { break };
                        done.push((i, run_case(target, args, limits)));
                    }
                    done
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().unwrap_or_default())
            .collect()
    });
    cases.sort_by_key(|(i, _)| *i);
    cases.into_iter().map(|(_, c)| c).collect()
}

/// What a property test saw: cases that exited 0, cases refused with an error, the broken
/// ones, and every case's time (for the slowest few in the summary).
#[derive(Debug, Default)]
pub struct Tally {
    /// Cases that exited 0.
    pub ok: usize,
    /// Cases that exited with a clear error.
    pub refused: usize,
    /// The findings.
    pub broken: Vec<Case>,
    times: Vec<(Duration, String)>,
}

impl Tally {
    /// Counts `cases`.
    pub fn add(&mut self, cases: Vec<Case>) {
        for case in cases {
            self.times.push((case.elapsed, case.args.join(" ")));
            match case.end {
                CaseEnd::Ok => self.ok += 1,
                CaseEnd::Refused(_) => self.refused += 1,
                CaseEnd::Broken(_) => self.broken.push(case),
            }
        }
    }

    /// The counts and the `slowest` slowest cases, one line each.
    pub fn summary(&self, seed: u64, slowest: usize) -> String {
        let mut lines = vec![format!(
            "{} cases: {} exit 0, {} refused, {} broken (seed {seed})",
            self.ok + self.refused + self.broken.len(),
            self.ok,
            self.refused,
            self.broken.len()
        )];
        let mut times = self.times.clone();
        times.sort();
        for (t, args) in times.iter().rev().take(slowest) {
            lines.push(format!("  {:.2} s  {args}", t.as_secs_f64()));
        }
        lines.join("\n")
    }
}

/// A one-line-per-case summary of the broken cases (empty when none).
pub fn findings(bin: &Path, cases: &[Case]) -> String {
    cases
        .iter()
        .filter_map(|c| match &c.end {
            CaseEnd::Broken(why) => Some(format!("{} {}: {why}", bin.display(), c.args.join(" "))),
            _ => None,
        })
        .collect::<Vec<_>>()
        .join("\n\n")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_flag_replaces_its_value_in_the_base_arguments() {
        let base: Vec<String> = ["--model", "m.onnx", "--runs", "3000", "--fast"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        assert_eq!(
            with_flag(&base, "--runs", "-1"),
            ["--model", "m.onnx", "--fast", "--runs=-1"]
        );
        assert_eq!(
            with_flag(&base, "--seconds", "nan"),
            [
                "--model",
                "m.onnx",
                "--runs",
                "3000",
                "--fast",
                "--seconds=nan"
            ]
        );
    }

    #[test]
    fn values_are_the_extremes_and_seeded_numbers() {
        let a = values(7, 3);
        assert_eq!(a.len(), EXTREME_VALUES.len() + 3);
        assert_eq!(a, values(7, 3), "seeded");
        assert!(a.iter().all(|v| v.parse::<f64>().is_ok() || v == "NaN"));
    }

    #[test]
    fn shell_cases_end_as_they_should() {
        let sh = |script: &str| CliTarget {
            bin: PathBuf::from("/bin/sh"),
            subcommand: vec!["-c".into(), script.into()],
            base: vec![],
            skip: vec![],
            env: vec![],
            cwd: None,
        };
        let limits = CaseLimits {
            timeout: Duration::from_millis(500),
            ..CaseLimits::default()
        };
        let end = |script: &str| run_case(&sh(script), &[], limits).end;
        assert_eq!(end("exit 0"), CaseEnd::Ok);
        assert_eq!(
            end("echo 'error: bad --x' >&2; exit 2"),
            CaseEnd::Refused("error: bad --x".into())
        );
        assert!(matches!(end("kill -ABRT $$"), CaseEnd::Broken(w) if w.contains("signal 6")));
        assert!(matches!(end("sleep 5"), CaseEnd::Broken(w) if w.contains("hang")));
        assert!(matches!(end("exit 3"), CaseEnd::Broken(w) if w.contains("nothing on stderr")));
        assert!(matches!(
            end("echo \"thread 'main' panicked at x\" >&2; exit 101"),
            CaseEnd::Broken(w) if w.contains("panicked")
        ));
    }
}
