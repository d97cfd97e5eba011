//! Real-time settings for the thread that runs a control loop (Linux).
//!
//! What a ros2_control deployment does before its loop starts: a `SCHED_FIFO` priority, so
//! no ordinary process preempts the loop; `mlockall(MCL_CURRENT | MCL_FUTURE)` and a
//! pre-faulted stack, so the loop never waits on a page fault; optionally the thread pinned
//! to one CPU. Each setting is applied to the calling thread only (affinity, priority) or to
//! the process (memory lock), and each is optional.
//!
//! Call [`apply`] once, after the model is loaded and every buffer of the loop is allocated
//! (locking memory first would lock the loader's transient allocations too). A setting the
//! process has no permission for fails with an error saying which capability or limit is
//! missing, and nothing after it is applied.

use std::io;

/// Which real-time settings to apply; [`RealtimeOptions::default`] applies none.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RealtimeOptions {
    /// `SCHED_FIFO` priority of the calling thread (1–99; ros2_control uses 50, the Linux
    /// IRQ threads run at 50, so 80 puts the loop above them).
    pub fifo_priority: Option<i32>,
    /// Lock all current and future pages of the process in RAM and pre-fault the stack.
    pub lock_memory: bool,
    /// Pin the calling thread to this CPU.
    pub cpu: Option<usize>,
}

/// What [`apply`] did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct RealtimeApplied {
    /// The thread's `SCHED_FIFO` priority, if one was set.
    pub fifo_priority: Option<i32>,
    /// Whether the process's memory is locked.
    pub memory_locked: bool,
    /// The CPU the thread is pinned to, if any.
    pub cpu: Option<usize>,
}

impl RealtimeApplied {
    /// One line for a report: `SCHED_FIFO 80, memory locked, CPU 1` or `off`.
    pub fn describe(&self) -> String {
        let mut parts = Vec::new();
        if let Some(p) = self.fifo_priority {
            parts.push(format!("SCHED_FIFO {p}"));
        }
        if self.memory_locked {
            parts.push("memory locked".to_string());
        }
        if let Some(c) = self.cpu {
            parts.push(format!("CPU {c}"));
        }
        if parts.is_empty() {
            "off".to_string()
        } else {
            parts.join(", ")
        }
    }
}

/// A real-time setting that could not be applied.
#[derive(Debug, thiserror::Error)]
pub enum RealtimeError {
    /// The priority is outside what `SCHED_FIFO` accepts.
    #[error("SCHED_FIFO priority {priority} is outside {min}..={max}")]
    PriorityRange {
        /// The priority asked for.
        priority: i32,
        /// The lowest priority the kernel accepts.
        min: i32,
        /// The highest.
        max: i32,
    },
    /// `sched_setscheduler` failed.
    #[error("cannot set SCHED_FIFO priority {priority}: {source}{}", permission_hint(source, "CAP_SYS_NICE", "rtprio", "run as root, grant the binary `sudo setcap cap_sys_nice,cap_ipc_lock+ep PATH`, or give the user `USER - rtprio 98` in /etc/security/limits.conf and log in again"))]
    Scheduler {
        /// The priority asked for.
        priority: i32,
        /// The OS error.
        source: io::Error,
    },
    /// `mlockall` failed.
    #[error("cannot lock the process's memory (mlockall): {source}{}", permission_hint(source, "CAP_IPC_LOCK", "memlock", "run as root, grant the binary `sudo setcap cap_sys_nice,cap_ipc_lock+ep PATH`, or give the user `USER - memlock unlimited` in /etc/security/limits.conf and log in again"))]
    LockMemory {
        /// The OS error.
        source: io::Error,
    },
    /// The CPU does not exist or is not allowed to this process.
    #[error("cannot pin the control thread to CPU {cpu}: {source} (this process may use CPUs {allowed}; pick one of them)")]
    Affinity {
        /// The CPU asked for.
        cpu: usize,
        /// The CPUs the process may run on, e.g. `0-1`.
        allowed: String,
        /// The OS error.
        source: io::Error,
    },
}

fn permission_hint(source: &io::Error, capability: &str, limit: &str, fix: &str) -> String {
    match source.raw_os_error() {
        Some(libc::EPERM) | Some(libc::EAGAIN) | Some(libc::ENOMEM) => format!(
            " (the process needs {capability} or a `{limit}` resource limit high enough: {fix})"
        ),
        _ => String::new(),
    }
}

/// Bytes of stack touched after locking memory, so the loop's first deep call does not fault.
const PREFAULT_STACK_BYTES: usize = 256 * 1024;

/// Applies `opts` to the calling thread (and, for the memory lock, the process): affinity,
/// then memory lock, then priority, so the thread is on its CPU with its pages resident by
/// the time nothing else may preempt it.
pub fn apply(opts: &RealtimeOptions) -> Result<RealtimeApplied, RealtimeError> {
    let mut applied = RealtimeApplied::default();
    if let Some(cpu) = opts.cpu {
        pin_to_cpu(cpu)?;
        applied.cpu = Some(cpu);
    }
    if opts.lock_memory {
        // SAFETY: mlockall takes flags only and changes no memory the program can see.
        if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } != 0 {
            return Err(RealtimeError::LockMemory {
                source: io::Error::last_os_error(),
            });
        }
        prefault_stack();
        applied.memory_locked = true;
    }
    if let Some(priority) = opts.fifo_priority {
        set_fifo(priority)?;
        applied.fifo_priority = Some(priority);
    }
    Ok(applied)
}

fn set_fifo(priority: i32) -> Result<(), RealtimeError> {
    // SAFETY: both calls take a policy constant and return a number.
    let (min, max) = unsafe {
        (
            libc::sched_get_priority_min(libc::SCHED_FIFO),
            libc::sched_get_priority_max(libc::SCHED_FIFO),
        )
    };
    if !(min..=max).contains(&priority) {
        return Err(RealtimeError::PriorityRange { priority, min, max });
    }
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: `param` is a valid sched_param that outlives the call; pid 0 is the caller.
    if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } != 0 {
        return Err(RealtimeError::Scheduler {
            priority,
            source: io::Error::last_os_error(),
        });
    }
    Ok(())
}

fn pin_to_cpu(cpu: usize) -> Result<(), RealtimeError> {
    // The allowed set is read only to name it in the error.
    let fail = |source| RealtimeError::Affinity {
        cpu,
        allowed: describe_cpus(&allowed_cpus()),
        source,
    };
    // CPU_SET indexes a fixed-size bit array: a CPU past it cannot be named at all.
    if cpu >= libc::CPU_SETSIZE as usize {
        return Err(fail(io::Error::from_raw_os_error(libc::EINVAL)));
    }
    // SAFETY: cpu_set_t is plain bits; all-zero is the empty set.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    // SAFETY: `cpu` < CPU_SETSIZE, checked above, so CPU_SET stays inside `set`.
    unsafe { libc::CPU_SET(cpu, &mut set) };
    // SAFETY: `set` is a valid cpu_set_t of the size passed; pid 0 is the calling thread.
    if unsafe { libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set) } != 0 {
        return Err(fail(io::Error::last_os_error()));
    }
    Ok(())
}

/// The CPUs the calling thread may run on.
fn allowed_cpus() -> Vec<usize> {
    // SAFETY: cpu_set_t is plain bits; all-zero is the empty set.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    // SAFETY: `set` is a writable cpu_set_t of the size passed; pid 0 is the calling thread.
    if unsafe { libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) } != 0
    {
        return Vec::new();
    }
    (0..libc::CPU_SETSIZE as usize)
        // SAFETY: every index is < CPU_SETSIZE, inside `set`.
        .filter(|&c| unsafe { libc::CPU_ISSET(c, &set) })
        .collect()
}

/// `0-3,6` for a sorted list of CPUs.
fn describe_cpus(cpus: &[usize]) -> String {
    if cpus.is_empty() {
        return "unknown".to_string();
    }
    let mut ranges: Vec<(usize, usize)> = Vec::new();
    for &c in cpus {
        match ranges.last_mut() {
            Some((_, end)) if *end + 1 == c => *end = c,
            _ => ranges.push((c, c)),
        }
    }
    ranges
        .iter()
        .map(|&(a, b)| {
            if a == b {
                a.to_string()
            } else {
                format!("{a}-{b}")
            }
        })
        .collect::<Vec<_>>()
        .join(",")
}

/// Touches `PREFAULT_STACK_BYTES` of stack so those pages are mapped (and, after mlockall,
/// locked) before the loop runs.
#[inline(never)]
fn prefault_stack() {
    let mut buf = [0u8; PREFAULT_STACK_BYTES];
    // Volatile writes, one per page, so the compiler keeps the touches.
    for i in (0..PREFAULT_STACK_BYTES).step_by(4096) {
        // SAFETY: `i` < PREFAULT_STACK_BYTES, inside `buf`.
        unsafe { std::ptr::write_volatile(buf.as_mut_ptr().add(i), 1) };
    }
    std::hint::black_box(&buf);
}

/// A thread's scheduling policy and priority (`sched_getscheduler`, `sched_getparam`).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Scheduling {
    policy: i32,
    priority: i32,
}

/// The calling thread's scheduling, `None` where it cannot be read.
pub(crate) fn current_scheduling() -> Option<Scheduling> {
    // SAFETY: queries of the calling thread (pid 0); `param` is a valid out-pointer.
    unsafe {
        let policy = libc::sched_getscheduler(0);
        let mut param: libc::sched_param = std::mem::zeroed();
        if policy < 0 || libc::sched_getparam(0, &mut param) != 0 {
            return None;
        }
        Some(Scheduling {
            policy,
            priority: param.sched_priority,
        })
    }
}

/// Gives the calling thread `scheduling` (what a thread created by a real-time thread should
/// run at). Ordinary scheduling is left as it is; a real-time one the process may not set
/// leaves the thread as it was (the creating thread had the permission, so this is rare).
pub(crate) fn set_scheduling(scheduling: Option<Scheduling>) {
    let Some(s) = scheduling else { return };
    if s.policy == libc::SCHED_OTHER {
        return;
    }
    let param = libc::sched_param {
        sched_priority: s.priority,
    };
    // SAFETY: sets the calling thread's (pid 0) policy from a valid `sched_param`.
    unsafe {
        libc::sched_setscheduler(0, s.policy, &param);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cpu_lists_read_as_ranges() {
        assert_eq!(describe_cpus(&[0, 1, 2, 3, 6]), "0-3,6");
        assert_eq!(describe_cpus(&[1]), "1");
        assert_eq!(describe_cpus(&[]), "unknown");
    }

    #[test]
    fn nothing_asked_nothing_applied() {
        let applied = apply(&RealtimeOptions::default()).unwrap();
        assert_eq!(applied, RealtimeApplied::default());
        assert_eq!(applied.describe(), "off");
    }

    #[test]
    fn a_cpu_outside_the_allowed_set_is_refused_naming_the_allowed_ones() {
        // Runs in its own thread so the test thread's affinity is never changed.
        let err = std::thread::spawn(|| {
            apply(&RealtimeOptions {
                cpu: Some(libc::CPU_SETSIZE as usize + 5),
                ..Default::default()
            })
        })
        .join()
        .unwrap()
        .unwrap_err();
        let msg = err.to_string();
        assert!(
            msg.contains("CPU 1029") && msg.contains("may use CPUs"),
            "{msg}"
        );
    }

    #[test]
    fn pinning_to_an_allowed_cpu_works() {
        let cpu = *allowed_cpus().last().expect("some CPU is allowed");
        let applied = std::thread::spawn(move || {
            let applied = apply(&RealtimeOptions {
                cpu: Some(cpu),
                ..Default::default()
            })
            .unwrap();
            assert_eq!(allowed_cpus(), vec![cpu]);
            applied
        })
        .join()
        .unwrap();
        assert_eq!(applied.describe(), format!("CPU {cpu}"));
    }

    #[test]
    fn an_out_of_range_priority_is_refused_before_any_syscall() {
        let err = apply(&RealtimeOptions {
            fifo_priority: Some(1000),
            ..Default::default()
        })
        .unwrap_err();
        assert!(matches!(err, RealtimeError::PriorityRange { .. }), "{err}");
        assert!(err.to_string().contains("1..=99"), "{err}");
    }

    #[test]
    fn fifo_is_set_on_the_calling_thread_or_refused_for_lack_of_permission() {
        // Its own thread: the test runner's threads keep their normal policy.
        std::thread::spawn(|| {
            match apply(&RealtimeOptions {
                fifo_priority: Some(1),
                ..Default::default()
            }) {
                Ok(applied) => {
                    assert_eq!(applied.describe(), "SCHED_FIFO 1");
                    // SAFETY: pid 0 is the calling thread; the call only returns a number.
                    assert_eq!(unsafe { libc::sched_getscheduler(0) }, libc::SCHED_FIFO);
                }
                Err(RealtimeError::Scheduler { source, .. }) => {
                    assert_eq!(source.raw_os_error(), Some(libc::EPERM), "{source}")
                }
                Err(e) => panic!("{e}"),
            }
        })
        .join()
        .unwrap();
    }

    #[test]
    fn a_refused_priority_names_the_capability_and_the_fix() {
        let err = RealtimeError::Scheduler {
            priority: 80,
            source: io::Error::from_raw_os_error(libc::EPERM),
        };
        let msg = err.to_string();
        assert!(
            msg.contains("CAP_SYS_NICE") && msg.contains("limits.conf") && msg.contains("setcap"),
            "{msg}"
        );
    }
}
