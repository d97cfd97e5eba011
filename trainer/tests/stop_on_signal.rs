//! SIGTERM and Ctrl-C stop `trainer train` at its next step with a checkpoint of everything so
//! far: every step the counters count is in the saved replay (the episodes in progress cut
//! short), the exit status is 128 + the signal's number, the error says how to resume, and
//! the resumed run continues from there. Ctrl-C is sent to the whole process group, as a
//! terminal sends it, so the actors' env processes receive it too and must outlive it.

mod common;

use std::os::unix::process::CommandExt;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use common::*;
use trainer::checkpoint::{self, Counters};
use trainer::obs_shape::ObsShape;
use trainer::replay::{Replay, REPLAY_FILE};

const REPLAY_CAPACITY: usize = 20_000;

fn args(runs: &Path, extra: &[&str]) -> Vec<String> {
    let mut args: Vec<String> = [
        "train",
        "--task",
        "cartpole_balance",
        "--frames",
        "200000",
        "--no-progress",
        "--save-replay",
        "--threads",
        "1",
        "--runs-dir",
        runs.to_str().unwrap(),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    for set in [
        "eval_episodes=1",
        "save_gif=false",
        &format!("replay_capacity={REPLAY_CAPACITY}"),
    ] {
        args.extend(["--set".into(), set.into()]);
    }
    args.extend(extra.iter().map(|s| s.to_string()));
    args
}

/// Waits until the run has logged an episode that `ready` accepts (its train.csv row's cells).
fn wait_for_row(child: &mut Child, runs: &Path, ready: impl Fn(&[String], &[String]) -> bool) {
    let start = Instant::now();
    loop {
        if let Some(dir) = only_run(runs, "cartpole_balance") {
            if dir.join("train.csv").exists() {
                let (h, rows) = read_csv(&dir.join("train.csv"));
                if rows.iter().any(|r| ready(&h, r)) {
                    return;
                }
            }
        }
        if let Ok(Some(status)) = child.try_wait() {
            panic!("the run ended ({status}) before the signal");
        }
        assert!(
            start.elapsed() < Duration::from_secs(600),
            "no such episode within 10 minutes"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// `trainer` with its output in files under `runs` (read by [`wait_for_exit`]).
fn spawn(runs: &Path, args: Vec<String>, own_group: bool) -> Child {
    let file = |name: &str| Stdio::from(std::fs::File::create(runs.join(name)).unwrap());
    let mut cmd = trainer();
    cmd.args(args).stdout(file("stdout")).stderr(file("stderr"));
    // A shell without job control starts `… &` with SIGINT ignored, and the trainer keeps an
    // ignored signal ignored (as `nohup` asks), so a suite started that way would pass that on
    // to the trainer: the run under test gets the default dispositions a terminal gives.
    // SAFETY: `signal` is async-signal-safe, and it is all the closure does between fork and exec.
    unsafe {
        cmd.pre_exec(|| {
            for signal in [libc::SIGINT, libc::SIGTERM, libc::SIGHUP] {
                libc::signal(signal, libc::SIG_DFL);
            }
            Ok(())
        });
    }
    if own_group {
        // Its own group, as a terminal's foreground job: the group gets the Ctrl-C.
        cmd.process_group(0);
    }
    cmd.spawn().expect("trainer starts")
}

/// Waits for the signalled run to exit (a hang at exit fails the test, not CI's clock);
/// returns its exit code, stdout and stderr.
fn wait_for_exit(child: &mut Child, runs: &Path) -> (Option<i32>, String, String) {
    let start = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break status;
        }
        if start.elapsed() > Duration::from_secs(300) {
            let _ = child.kill();
            panic!("the run did not exit within 5 minutes of the signal");
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    let read = |name: &str| std::fs::read_to_string(runs.join(name)).unwrap();
    (status.code(), read("stdout"), read("stderr"))
}

/// The counters of the run's checkpoint after a stop, checked against its saved replay.
fn stopped_run(child: &mut Child, runs: &Path, signal: i32, layout: ObsShape) -> Counters {
    let (code, out, err) = wait_for_exit(child, runs);
    assert_eq!(code, Some(128 + signal), "{err}");
    let dir = only_run(runs, "cartpole_balance").unwrap();
    assert_eq!(
        out.lines().last().map(std::path::PathBuf::from),
        Some(dir.clone()),
        "the run directory is printed last"
    );
    let counters = checkpoint::load(&dir.join(checkpoint::CHECKPOINT_FILE))
        .expect("the checkpoint of the stop")
        .state
        .counters;
    let frame = counters.global_step * 2;
    assert!(
        err.contains(&format!("stopped on request at frame {frame}"))
            && err.contains(&format!("--resume {}", dir.display())),
        "{err}"
    );
    let replay = Replay::load(&dir.join(REPLAY_FILE), layout, 1, REPLAY_CAPACITY).unwrap();
    assert_eq!(
        replay.steps_added(),
        counters.global_step,
        "every step counted is in the replay"
    );
    counters
}

fn cell(h: &[String], r: &[String], name: &str) -> String {
    r[h.iter().position(|c| c == name).unwrap()].clone()
}

#[test]
fn sigterm_stops_a_state_run_mid_episode_and_it_resumes_from_there() {
    let runs = scratch("sigterm");
    let state = [
        "--obs",
        "state",
        "--set",
        "seed_frames=1000",
        "--set",
        "batch_size=32",
        "--set",
        "hidden_dim=64",
    ];
    let mut child = spawn(&runs, args(&runs, &state), false);
    // An episode logged with updates behind it: the learner is past the seed phase.
    wait_for_row(&mut child, &runs, |h, r| {
        !cell(h, r, "critic_loss").is_empty()
    });
    let sent = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(sent.success());
    let at_stop = stopped_run(&mut child, &runs, 15, ObsShape::State { dim: 5 });
    assert!(at_stop.updates > 0);

    // The resume continues from the stop's step, not from a periodic checkpoint's.
    let target = at_stop.global_step * 2 + 2000;
    let dir = only_run(&runs, "cartpole_balance").unwrap();
    let out = run_ok(trainer().args([
        "train",
        "--no-progress",
        "--resume",
        dir.to_str().unwrap(),
        "--frames",
        &target.to_string(),
    ]));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains(&format!("resumed at frame {}", at_stop.global_step * 2)),
        "{err}"
    );
    let end = checkpoint::load(&dir.join(checkpoint::CHECKPOINT_FILE))
        .unwrap()
        .state
        .counters;
    assert_eq!(end.global_step * 2, target);
    assert!(end.updates > at_stop.updates);
    let (h, rows) = read_csv(&dir.join("train.csv"));
    let frames = column(&h, &rows, "frame");
    assert!(
        frames.windows(2).all(|w| w[0] < w[1]),
        "train.csv frames: {frames:?}"
    );
    std::fs::remove_dir_all(&runs).unwrap();
}

#[test]
fn ctrl_c_to_the_process_group_stops_pixel_actors_with_a_checkpoint() {
    let runs = scratch("ctrl-c");
    let mut child = spawn(&runs, args(&runs, &["--actors", "2"]), true);
    let group = child.id();
    wait_for_row(&mut child, &runs, |_, _| true);
    let sent = Command::new("kill")
        .args(["-INT", "--", &format!("-{group}")])
        .status()
        .unwrap();
    assert!(sent.success());
    let at_stop = stopped_run(
        &mut child,
        &runs,
        2,
        ObsShape::Pixels {
            stack: 3,
            height: 84,
            width: 84,
        },
    );
    assert!(at_stop.global_episode >= 1);
    // The env processes end with their parent.
    let start = Instant::now();
    loop {
        let left = Command::new("pgrep")
            .args(["-g", &group.to_string()])
            .output()
            .unwrap();
        if left.stdout.is_empty() {
            break;
        }
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "processes left in the run's group: {}",
            String::from_utf8_lossy(&left.stdout)
        );
        std::thread::sleep(Duration::from_millis(100));
    }
    std::fs::remove_dir_all(&runs).unwrap();
}
