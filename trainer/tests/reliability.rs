//! What users hit with the `trainer` binary (issue #26): flags out of range are refused, not
//! panicked on; no temporary file outlives an error or a signal; an export's check keeps its
//! memory; a wait for a broker says so and ends at the first SIGTERM; one trainer per run
//! directory; and each message names the thing and the fix.

mod common;

use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Output, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use common::redis_server::RedisServer;
use common::{run_ok, scratch, trainer};

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// Runs `trainer args`, expecting it to fail; returns its stderr.
fn fails(args: &[&str]) -> String {
    fails_in(trainer(), args)
}

/// [`fails`] for the `actor` binary.
fn actor_fails(args: &[&str]) -> String {
    fails_in(common::actor(), args)
}

fn fails_in(mut bin: std::process::Command, args: &[&str]) -> String {
    let out = bin
        .args(args)
        .env("RUST_BACKTRACE", "0")
        .output()
        .expect("the binary runs");
    let text = stderr(&out);
    assert!(!out.status.success(), "{args:?} succeeded:\n{text}");
    assert!(!text.contains("panicked"), "{args:?} panicked:\n{text}");
    text
}

/// A finished 1000-frame cartpole_balance state run (under 2 s), shared by the tests that only
/// read it or resume it; made once per test binary.
fn fixture_run() -> &'static Path {
    static RUN: OnceLock<PathBuf> = OnceLock::new();
    RUN.get_or_init(|| {
        let runs = std::env::temp_dir().join(format!("d3rq-reliability-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&runs);
        let out = run_ok(trainer().args(common::tiny_state_run(&runs, 1000)));
        common::run_dir_of(&out)
    })
}

/// Every file and directory under `dir` whose name marks a temporary.
fn temporaries(dir: &Path) -> Vec<PathBuf> {
    let mut found = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).into_iter().flatten().flatten() {
            let path = entry.path();
            let name = entry.file_name().to_string_lossy().into_owned();
            if name.contains(".tmp") || name.contains(".partial") {
                found.push(path.clone());
            }
            if path.is_dir() {
                stack.push(path);
            }
        }
    }
    found
}

fn wait_exit(child: &mut Child, limit: Duration) -> std::process::ExitStatus {
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return status;
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            panic!("process did not exit within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn wait_for(what: &str, limit: Duration, mut done: impl FnMut() -> bool) {
    let start = Instant::now();
    while !done() {
        assert!(start.elapsed() < limit, "no {what} within {limit:?}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn sigterm(child: &Child) {
    // SAFETY: kill only sends a signal to the pid of a child this test started and has not
    // reaped yet.
    unsafe {
        libc::kill(child.id() as i32, libc::SIGTERM);
    }
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .unwrap()
}

#[test]
fn duration_flags_and_values_out_of_range_are_refused_with_the_range() {
    let url = format!("redis://127.0.0.1:{}/0", free_port());
    for bad in ["1e30", "nan", "-1", "inf"] {
        let e = actor_fails(&["--broker", &url, "--learner-timeout", bad]);
        assert!(
            e.contains(&format!(
                "{bad} is not a number of seconds from 0 to 604800"
            )),
            "{bad}: {e}"
        );
    }
    let e = actor_fails(&["--broker", &url, "--policy-every", "1e300"]);
    assert!(
        e.contains("1e300 is not a number of seconds from 0 to 604800"),
        "{e}"
    );
    let e = fails(&["config", "--set", "worker_timeout_seconds=1e30"]);
    assert!(
        e.contains("worker_timeout_seconds")
            && e.contains("1e30 is not a positive number of seconds, at most 604800"),
        "{e}"
    );
}

#[test]
fn counts_beyond_toml_integers_are_a_range_error_not_minus_one() {
    let e = fails(&["train", "--frames", "18446744073709551615"]);
    assert!(
        e.contains("not a whole number from 0 to 9223372036854775807") && !e.contains("`-1`"),
        "{e}"
    );
    let e = fails(&["config", "--set", "train_frames=-1"]);
    assert!(
        e.contains("`train_frames` = -1: must be a whole number from 0 to 9223372036854775807"),
        "{e}"
    );
}

#[test]
fn a_run_that_fails_leaves_no_temporary_file() {
    let runs = scratch("failed-run-temporaries");
    let mut args = vec!["train", "--task", "cartpole_swingup", "--obs", "state"];
    args.extend(["--frames", "2000", "--no-progress", "--runs-dir"]);
    args.push(runs.to_str().unwrap());
    // The GIF of the first evaluation is being written when the replay refuses the episode.
    for set in ["replay_capacity=10", "seed_frames=200", "batch_size=64"] {
        args.extend(["--set", set]);
    }
    let e = fails(&args);
    assert!(e.contains("replay_capacity"), "{e}");
    let left = temporaries(&runs);
    assert!(left.is_empty(), "left behind: {left:?}");
}

#[test]
fn export_names_a_file_in_the_way_and_bounds_its_check() {
    let e = fails(&["export", "--run", "nowhere", "--out", "/etc/passwd/x.onnx"]);
    assert!(
        e.contains("/etc/passwd is not a directory") && !e.contains("os error 17"),
        "{e}"
    );
    for bad in ["100000000", "0"] {
        let e = fails(&[
            "export",
            "--run",
            "nowhere",
            "--out",
            "x.onnx",
            "--check-observations",
            bad,
        ]);
        assert!(e.contains("not a count from 1 to 1000000"), "{bad}: {e}");
    }
}

/// Peak resident memory of process `pid` in kB (`VmHWM`).
fn peak_rss_kb(pid: u32) -> u64 {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .unwrap_or_default()
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .unwrap_or(0)
}

#[test]
fn sigterm_during_an_export_check_removes_its_temporary_and_memory_stays_flat() {
    let run = fixture_run();
    let out_dir = scratch("export-sigterm");
    let out = out_dir.join("policy.onnx");
    let mut child = trainer()
        .args(["export", "--run", run.to_str().unwrap(), "--out"])
        .arg(&out)
        .args(["--check-observations", "1000000"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    wait_for("temporary export file", Duration::from_secs(60), || {
        !temporaries(&out_dir).is_empty()
    });
    // A million observations at once took 12.8 GB; in chunks the check stays small. The
    // signal must come well before the check ends: it takes ≈ 1.4 s on a quiet 2-core Zen 5
    // (a 2 s wait here let it finish first).
    std::thread::sleep(Duration::from_millis(300));
    let peak_kb = peak_rss_kb(child.id());
    sigterm(&child);
    let status = wait_exit(&mut child, Duration::from_secs(20));
    let mut text = String::new();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut text)
        .unwrap();
    assert_eq!(status.code(), Some(128 + libc::SIGTERM), "{text}");
    assert!(text.contains("SIGTERM: export stopped"), "{text}");
    let left = temporaries(&out_dir);
    assert!(left.is_empty() && !out.exists(), "left behind: {left:?}");
    assert!(
        peak_kb > 0 && peak_kb < 1_500_000,
        "the check peaked at {peak_kb} kB"
    );
}

#[test]
fn resume_with_another_task_names_both_tasks() {
    let run = fixture_run();
    let e = fails(&[
        "train",
        "--no-progress",
        "--resume",
        run.to_str().unwrap(),
        "--task",
        "walker_walk",
    ]);
    assert!(
        e.contains("the run is for task cartpole_balance, not walker_walk")
            && e.contains("drop --task"),
        "{e}"
    );
}

#[test]
fn a_second_trainer_on_a_run_directory_is_refused_naming_the_first() {
    let runs = scratch("run-lock");
    let out = run_ok(trainer().args(common::tiny_state_run(&runs, 1000)));
    let run = common::run_dir_of(&out);
    // A lock file left by a process that is gone blocks nothing.
    std::fs::write(run.join(".lock"), "pid 999999\n").unwrap();
    let mut first = trainer()
        .args(["train", "--no-progress", "--resume"])
        .arg(&run)
        .args(["--frames", "2000000"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let pid = first.id();
    wait_for("the first trainer's lock", Duration::from_secs(60), || {
        std::fs::read_to_string(run.join(".lock"))
            .is_ok_and(|t| t.contains(&format!("pid {pid}\n")))
    });
    let e = fails(&["train", "--no-progress", "--resume", run.to_str().unwrap()]);
    assert!(
        e.contains("is in use by another trainer") && e.contains(&format!("kill -TERM {pid}")),
        "{e}"
    );
    sigterm(&first);
    let status = wait_exit(&mut first, Duration::from_secs(60));
    assert_eq!(status.code(), Some(128 + libc::SIGTERM));
    // The lock went with its process: the run resumes (and is stopped at once, finished).
    let again = trainer()
        .args(["train", "--no-progress", "--resume"])
        .arg(&run)
        .args(["--frames", "1000"])
        .output()
        .unwrap();
    assert!(!stderr(&again).contains("in use"), "{}", stderr(&again));
}

#[test]
fn compare_says_a_zero_frame_limit_is_not_usable() {
    let e = fails(&["compare", "nowhere", "--max-frame", "0"]);
    assert!(
        e.contains("--max-frame 0 is not a usable frame limit") && !e.contains("pass --max-frame"),
        "{e}"
    );
}

#[test]
fn a_learner_waiting_for_a_broker_says_so_and_stops_at_the_first_sigterm() {
    let runs = scratch("broker-wait");
    let url = format!("redis://127.0.0.1:{}/0", free_port());
    let log = runs.join("learner.log");
    let mut child = trainer()
        .args(["train", "--task", "cartpole_balance", "--obs", "state"])
        .args(["--actors", "0", "--broker", &url, "--no-progress"])
        .arg("--runs-dir")
        .arg(&*runs)
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&log).unwrap())
        .spawn()
        .unwrap();
    let read = || std::fs::read_to_string(&log).unwrap_or_default();
    wait_for("a line about the wait", Duration::from_secs(30), || {
        read().contains("waiting for it")
    });
    sigterm(&child);
    let status = wait_exit(&mut child, Duration::from_secs(10));
    let text = read();
    assert_eq!(status.code(), Some(128 + libc::SIGTERM), "{text}");
    assert!(
        text.contains(&format!("stopped while waiting for the broker {url}")),
        "{text}"
    );
}

#[test]
fn a_port_that_is_not_redis_is_named() {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    std::thread::spawn(move || {
        for stream in listener.incoming().flatten() {
            let mut stream = stream;
            let _ = stream.write_all(b"HTTP/1.1 400 Bad Request\r\n\r\n");
        }
    });
    let url = format!("redis://127.0.0.1:{port}/0");
    let e = actor_fails(&["--broker", &url, "--learner-timeout", "5"]);
    assert!(
        e.contains(&format!(
            "127.0.0.1:{port} answers, but it is not a Redis server"
        )),
        "{e}"
    );
}

#[test]
fn an_actor_given_an_unknown_run_id_says_it_was_not_found() {
    let server = RedisServer::start("unknown-run", None);
    let e = actor_fails(&[
        "--broker",
        &server.url(),
        "--run",
        "nonexistent",
        "--learner-timeout",
        "1",
    ]);
    assert!(
        e.contains("waiting for run \"nonexistent\"")
            && e.contains("run id \"nonexistent\" was not found")
            && e.contains("task/STAMP_sSEED"),
        "{e}"
    );
}

#[test]
fn trainer_actor_says_where_the_actor_went() {
    let e = fails(&[
        "actor",
        "--broker",
        "redis://127.0.0.1:1/0",
        "--weights-every",
        "1",
    ]);
    assert!(
        e.contains("`actor --broker redis://127.0.0.1:1/0 --policy-every 1`")
            && e.contains("cargo build --release -p actor"),
        "{e}"
    );
}

#[test]
fn a_research_command_says_it_is_trainer_labs_and_a_typo_is_refused() {
    let e = fails(&["bench-update", "--obs", "state"]);
    assert!(
        e.contains("`trainer-lab bench-update --obs state`") && e.contains("target/release"),
        "{e}"
    );
    let e = fails(&["trian", "--task", "cartpole_balance"]);
    assert!(
        e.contains("unrecognized subcommand 'trian'") && e.contains("train, export"),
        "{e}"
    );
}
