//! The process backend of `VecPixelEnv`: `dmc worker` children give the same bytes,
//! rewards and errors as in-process envs, and a broken child is named, never a hang.

mod support;

use std::path::PathBuf;
use std::process::Command;

use dmc::rng::RandomState;
use dmc::{PixelEnv, PixelOptions, VecPixelEnv};

fn xml_dir() -> PathBuf {
    support::reference_dir().join("xml")
}

fn worker_command() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_dmc"));
    c.arg("worker");
    c
}

/// Sends `signal` (`-KILL`, `-STOP`, `-0` to probe) to `pid`; whether `kill` succeeded.
fn kill(signal: &str, pid: u32) -> bool {
    Command::new("kill")
        .args([signal, &pid.to_string()])
        .output()
        .unwrap()
        .status
        .success()
}

fn spawn(n: usize, opts: PixelOptions) -> VecPixelEnv {
    let def = dmc::suite::get("cartpole_swingup").unwrap();
    VecPixelEnv::spawn_processes(def, &xml_dir(), opts, n, worker_command()).unwrap()
}

fn fast() -> PixelOptions {
    PixelOptions {
        look: dmc::Look::Fast,
        ..PixelOptions::default()
    }
}

#[test]
fn processes_match_single_envs_byte_for_byte() {
    // dm_control's look (shadows, multisampling): the pixels most sensitive to any
    // difference in how the worker renders.
    let def = dmc::suite::get("cartpole_swingup").unwrap();
    let opts = PixelOptions::default();
    let mut venv = spawn(2, opts.clone());
    assert_eq!(venv.len(), 2);
    assert_eq!(venv.worker_pids().map(|p| p.len()), Some(2));
    let mut singles: Vec<PixelEnv> = (0..2)
        .map(|_| PixelEnv::new(def, &xml_dir(), opts.clone()).unwrap())
        .collect();
    let n = venv.observation_len();
    assert_eq!(n, singles[0].observation().len());
    let a = venv.action_len();
    let obs = venv.reset(&[Some(10), Some(11)]).unwrap().to_vec();
    for (i, s) in singles.iter_mut().enumerate() {
        assert_eq!(
            &obs[i * n..(i + 1) * n],
            s.reset(Some(10 + i as u32)).unwrap().observation
        );
    }
    let mut rng = RandomState::new(3);
    let mut actions = vec![0f32; 2 * a];
    for k in 0..40 {
        if k == 25 {
            // A reset without seeds continues each env's own generator.
            let obs = venv.reset(&[None, None]).unwrap().to_vec();
            for (i, s) in singles.iter_mut().enumerate() {
                assert_eq!(&obs[i * n..(i + 1) * n], s.reset(None).unwrap().observation);
            }
        }
        for x in actions.iter_mut() {
            *x = (2.0 * rng.random_sample() - 1.0) as f32;
        }
        let (obs, results) = venv.step(&actions).unwrap();
        let (obs, results) = (obs.to_vec(), results.to_vec());
        for (i, s) in singles.iter_mut().enumerate() {
            let step = s.step(&actions[i * a..(i + 1) * a]).unwrap();
            assert!(
                obs[i * n..(i + 1) * n] == *step.observation,
                "env {i}, step {k}: observations differ"
            );
            assert_eq!(
                results[i].reward.to_bits(),
                step.reward.to_bits(),
                "step {k}"
            );
            assert_eq!(results[i].discount, step.discount);
            assert_eq!(results[i].last, step.last);
        }
    }
}

#[test]
fn bad_actions_are_the_thread_backends_errors_and_the_env_keeps_working() {
    let def = dmc::suite::get("cartpole_swingup").unwrap();
    let mut procs = spawn(2, fast());
    let mut threads = VecPixelEnv::new(def, &xml_dir(), fast(), 2).unwrap();
    procs.reset(&[Some(1), Some(2)]).unwrap();
    threads.reset(&[Some(1), Some(2)]).unwrap();
    for bad in [
        &[0.0f32][..],
        &[0.0, 0.0, 0.0],
        &[f32::NAN, 0.0],
        &[0.0, f32::INFINITY],
    ] {
        let p = procs.step(bad).unwrap_err();
        let t = threads.step(bad).unwrap_err();
        assert!(matches!(p, dmc::Error::BadAction { .. }), "{p}");
        assert_eq!(p.to_string(), t.to_string());
    }
    // A wrong length moved nothing; a NaN moved only the other env, in both backends.
    // Both still step, and still agree.
    for k in 0..5 {
        let actions = [0.2 * k as f32 - 0.4, 0.5];
        let (po, pr) = procs.step(&actions).unwrap();
        let (po, pr) = (po.to_vec(), pr.to_vec());
        let (to, tr) = threads.step(&actions).unwrap();
        assert!(po == to, "step {k}: observations differ");
        assert_eq!(pr, tr);
    }
    // Dropping stops and reaps the workers (a zombie would still have a /proc entry).
    let pids = procs.worker_pids().unwrap();
    drop(procs);
    for pid in pids {
        assert!(
            !std::path::Path::new(&format!("/proc/{pid}")).exists(),
            "worker {pid} was not reaped"
        );
    }
}

#[test]
fn a_killed_worker_is_named_and_keeps_failing() {
    let mut venv = spawn(2, fast());
    venv.reset(&[Some(0), Some(1)]).unwrap();
    let pid = venv.worker_pids().unwrap()[1];
    assert!(kill("-KILL", pid));
    let e = venv.step(&[0.0, 0.0]).unwrap_err().to_string();
    assert!(e.contains("worker 1"), "{e}");
    assert!(e.contains(&format!("pid {pid}")), "{e}");
    assert!(e.contains("SIGKILL"), "{e}");
    // Every later call says the same, without stepping (or waiting on) anything.
    let again = venv.reset(&[None, None]).unwrap_err().to_string();
    assert_eq!(again, e);
}

#[test]
fn a_worker_that_hangs_without_exiting_times_out_and_is_killed() {
    let def = dmc::suite::get("cartpole_swingup").unwrap();
    let timeout = std::time::Duration::from_secs(2);
    // Building the env may take longer than that on a loaded machine; only the reply to a
    // command is under test.
    let options = dmc::ProcessOptions {
        start_timeout: std::time::Duration::from_secs(120),
        reply_timeout: timeout,
    };
    let mut venv =
        VecPixelEnv::spawn_processes_with(def, &xml_dir(), fast(), 2, worker_command(), options)
            .unwrap();
    venv.reset(&[Some(0), Some(1)]).unwrap();
    // SIGSTOP: the process is alive, holds its pipes open, and never answers.
    let pid = venv.worker_pids().unwrap()[0];
    assert!(kill("-STOP", pid));
    let start = std::time::Instant::now();
    let e = venv.step(&[0.0, 0.0]).unwrap_err().to_string();
    let waited = start.elapsed();
    assert!(waited >= timeout && waited.as_secs() < 15, "{waited:?}");
    assert!(
        e.contains("worker 0") && e.contains(&format!("pid {pid}")),
        "{e}"
    );
    assert!(e.contains("no reply within 2s"), "{e}");
    assert!(e.contains("killed"), "{e}");
    // It was reaped: no such process any more.
    assert!(!kill("-0", pid), "worker {pid} still exists");
    assert_eq!(venv.reset(&[None, None]).unwrap_err().to_string(), e);

    // Hanging before the env is built: the wait for its ready reply is bounded too.
    let mut c = Command::new("sh");
    c.args(["-c", "exec sleep 30"]);
    let start = std::time::Instant::now();
    let silent = dmc::ProcessOptions {
        start_timeout: timeout,
        reply_timeout: timeout,
    };
    let e = VecPixelEnv::spawn_processes_with(def, &xml_dir(), fast(), 1, c, silent)
        .err()
        .expect("a silent worker is an error")
        .to_string();
    assert!(start.elapsed().as_secs() < 15, "it waited for the child");
    assert!(
        e.contains("starting its env") && e.contains("no reply within"),
        "{e}"
    );
}

#[test]
fn a_worker_that_exits_is_named_with_its_status_and_stderr() {
    let def = dmc::suite::get("cartpole_swingup").unwrap();
    let mut c = Command::new("sh");
    c.args(["-c", "echo 'no env here' >&2; exit 3"]);
    let e = VecPixelEnv::spawn_processes(def, &xml_dir(), fast(), 2, c)
        .err()
        .expect("an exiting worker is an error")
        .to_string();
    assert!(e.contains("worker 0"), "{e}");
    assert!(e.contains("exit status: 3"), "{e}");
    assert!(e.contains("no env here"), "{e}");
}

#[test]
fn a_worker_that_writes_garbage_is_an_error_not_a_hang() {
    let def = dmc::suite::get("cartpole_swingup").unwrap();
    // The wrong program: prints text and keeps running.
    let mut c = Command::new("sh");
    c.args(["-c", "echo 'Usage: something else'; exec sleep 30"]);
    let start = std::time::Instant::now();
    let e = VecPixelEnv::spawn_processes(def, &xml_dir(), fast(), 1, c)
        .err()
        .expect("garbage is an error")
        .to_string();
    assert!(e.contains("worker 0") && e.contains("Usag"), "{e}");
    assert!(e.contains("killed"), "{e}");
    assert!(start.elapsed().as_secs() < 20, "it waited for the child");
}

#[test]
fn a_missing_program_and_an_unknown_xml_dir_are_clear_errors() {
    let def = dmc::suite::get("cartpole_swingup").unwrap();
    let e = VecPixelEnv::spawn_processes(
        def,
        &xml_dir(),
        fast(),
        1,
        Command::new("/nonexistent/dmc-worker"),
    )
    .err()
    .unwrap()
    .to_string();
    assert!(e.contains("worker 0") && e.contains("cannot start"), "{e}");
    // The worker's own env error comes back as the same error as in-process.
    let missing = std::path::Path::new("/nonexistent/xml");
    let p = VecPixelEnv::spawn_processes(def, missing, fast(), 1, worker_command())
        .err()
        .unwrap();
    let t = VecPixelEnv::new(def, missing, fast(), 1).err().unwrap();
    assert_eq!(p.to_string(), t.to_string());
}

#[test]
fn serve_refuses_another_protocol_version() {
    let mut hello = b"DMCW".to_vec();
    hello.extend_from_slice(&(dmc::worker::PROTOCOL_VERSION + 1).to_le_bytes());
    let mut out = Vec::new();
    let e = dmc::worker::serve(&hello[..], &mut out).unwrap_err();
    assert!(matches!(e, dmc::worker::WorkerError::Version { .. }), "{e}");
    // It also told the parent why, as an error reply.
    assert_eq!(&out[..5], b"DMCR\x01");
    assert!(String::from_utf8_lossy(&out).contains("protocol version"));
}
