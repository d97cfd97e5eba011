//! Remote actors through a real Redis (`redis-server` started by each test on a free loopback
//! port): frames arrive byte-identical, a learner and two `actor` processes survive a
//! killed actor, a late one and a broker restart, an actor is held to the ratio within its
//! episode, and actors leave cleanly when the learner is
//! gone or the password is wrong.

mod common;

use std::path::Path;
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

use common::redis_server::RedisServer;
use common::{column, read_csv, scratch, trainer};
use toml::Table;
use trainer::broker::pace::{InFlight, REPORT_EVERY};
use trainer::broker::setup::REMOTE_SEED_STREAMS;
use trainer::broker::{run_description, LearnerBroker, Received, RunShape};
use trainer::config::{Config, UserLayers};
use trainer::env::make_env;
use trainer::replay::ObsRef;
use trainer::rng::Rng;

fn config(sets: &[&str]) -> Config {
    Config::resolve(&UserLayers {
        file: None,
        sets: sets.iter().map(|s| s.to_string()).collect(),
        flags: Table::new(),
    })
    .unwrap()
}

fn actor(url: &str, log: &Path, extra: &[&str]) -> Child {
    common::actor()
        .args(["--broker", url, "--learner-timeout", "60"])
        .args(extra)
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(log).unwrap())
        .spawn()
        .expect("the actor starts")
}

/// The learner's side of a run on the broker, without a learner (the test plays it).
fn open_learner(url: &str, shape: RunShape, config: &Config) -> LearnerBroker {
    LearnerBroker::open(url, shape, run_description(config).unwrap(), None).unwrap()
}

/// The next episode the test's learner takes from the broker, within `limit`.
fn next_episode(learner: &mut LearnerBroker, limit: Duration) -> Received {
    let start = Instant::now();
    loop {
        learner.heartbeat_if_due().unwrap();
        let mut got = learner.poll().unwrap();
        if !got.is_empty() {
            return got.remove(0);
        }
        assert!(
            start.elapsed() < limit,
            "no episode arrived within {limit:?}"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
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
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn pixel_frames_arrive_byte_identical() {
    let server = RedisServer::start("pixels", None);
    let config = config(&[
        "task=cartpole_balance",
        "obs=pixels",
        "seed=7",
        "save_gif=false",
    ]);
    let env = make_env(&config, false).unwrap();
    let shape = RunShape {
        run: "cartpole_balance/test_s7".into(),
        task: config.task.clone(),
        layout: env.obs_shape(),
        action_dim: env.action_dim(),
    };
    drop(env);
    let mut learner = open_learner(&server.url(), shape, &config);
    // Seed phase: the actor acts uniformly at random and needs no policy.
    learner.publish_limits(0, u64::MAX, u64::MAX).unwrap();
    let dir = scratch("broker-pixels");
    let mut child = actor(&server.url(), &dir.join("actor.log"), &[]);
    let received = next_episode(&mut learner, Duration::from_secs(300));
    learner.finish().unwrap();
    assert!(wait_exit(&mut child, Duration::from_secs(120)).success());
    assert_eq!(received.info.actor, 1);
    assert_eq!(learner.dropped(), 0);

    // Replay the actor's episode here from its seed and actions: every frame must be the
    // one that crossed the wire.
    let mut env = make_env(&config, false).unwrap();
    let seed = Rng::for_stream(config.seed, REMOTE_SEED_STREAMS + received.info.actor).next_u64();
    env.reset(Some(seed as u32)).unwrap();
    let e = &received.episode;
    let n = 3 * 84 * 84;
    let a = env.action_dim();
    assert_eq!(e.frames().len(), (e.len() + 1) * n);
    let frame = |obs: ObsRef<'_>| match obs {
        ObsRef::Frame(f) => f.to_vec(),
        ObsRef::State(_) => panic!("pixel env"),
    };
    assert!(
        frame(env.replay_obs()) == e.frames()[..n],
        "reset frame differs"
    );
    let mut ret = 0.0;
    for t in 0..e.len() {
        let out = env.step(&e.actions()[t * a..(t + 1) * a]).unwrap();
        ret += out.reward as f64;
        assert_eq!(out.reward, e.rewards()[t], "reward at step {t}");
        assert!(
            frame(env.replay_obs()) == e.frames()[(t + 1) * n..(t + 2) * n],
            "frame {} differs",
            t + 1
        );
    }
    assert!((ret - received.info.episode_return).abs() < 1e-3);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn actors_leave_when_the_learner_is_gone_and_a_wrong_password_is_refused() {
    let server = RedisServer::start("gone", Some("s3cret"));
    let config = config(&["task=cartpole_balance", "obs=state"]);
    let shape = RunShape {
        run: "cartpole_balance/gone_s1".into(),
        task: config.task.clone(),
        layout: trainer::obs_shape::ObsShape::State { dim: 5 },
        action_dim: 1,
    };
    let mut learner = open_learner(&server.url(), shape, &config);
    learner.publish_limits(0, 0, 0).unwrap(); // the actor must wait
    let dir = scratch("broker-gone");
    let log = dir.join("actor.log");
    let mut child = common::actor()
        .args(["--broker", &server.url(), "--learner-timeout", "1"])
        .stderr(std::fs::File::create(&log).unwrap())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while !std::fs::read_to_string(&log)
        .unwrap_or_default()
        .contains("joined run")
    {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "the actor never joined"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    // The learner gone: its heartbeat thread stops with it, and the key's expiry is not
    // waited for.
    drop(learner);
    redis::cmd("DEL")
        .arg("d3rq:run:cartpole_balance/gone_s1:alive")
        .exec(&mut server.connection())
        .unwrap();
    let status = wait_exit(&mut child, Duration::from_secs(60));
    let text = std::fs::read_to_string(&log).unwrap();
    assert!(!status.success(), "{text}");
    assert!(
        text.contains("has not been seen for") && text.contains("cartpole_balance/gone_s1"),
        "{text}"
    );
    assert!(
        !text.contains("s3cret"),
        "the password is not printed: {text}"
    );

    let wrong = server.url().replace("s3cret", "wrong");
    let out = common::actor()
        .args(["--broker", &wrong, "--learner-timeout", "5"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        text.contains("refused the login") && text.contains("***"),
        "{text}"
    );
    assert!(
        !text.contains("wrong@"),
        "the password is not printed: {text}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_remote_actor_is_held_to_the_ratio_within_its_episode() {
    let server = RedisServer::start("pace", None);
    let config = config(&["task=cartpole_balance", "obs=state"]);
    let shape = RunShape {
        run: "cartpole_balance/pace_s1".into(),
        task: config.task.clone(),
        layout: trainer::obs_shape::ObsShape::State { dim: 5 },
        action_dim: 1,
    };
    let mut learner = open_learner(&server.url(), shape, &config);
    // The learner's part: count the actor's progress and publish it against a bound of 100
    // steps (in the seed phase: the actor acts uniformly, without a policy).
    let dir = scratch("broker-pace");
    let mut child = actor(&server.url(), &dir.join("actor.log"), &[]);
    let start = Instant::now();
    fn count(learner: &mut LearnerBroker) -> InFlight {
        learner.heartbeat_if_due().unwrap();
        let in_flight = learner.in_flight().unwrap();
        learner.publish_limits(in_flight.steps(), 100, 100).unwrap();
        in_flight
    }
    while count(&mut learner).acting < 100 {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "the actor never reported its progress to the bound"
        );
        std::thread::sleep(Duration::from_millis(1));
    }
    // It stops at a report past the bound, mid-episode (unpaced, it acts its 500 steps in
    // tens of ms), and waits there.
    std::thread::sleep(Duration::from_millis(100));
    let held = count(&mut learner);
    std::thread::sleep(Duration::from_millis(500));
    assert_eq!(count(&mut learner), held, "the actor went on");
    assert!(
        (100..500).contains(&held.acting) && held.acting.is_multiple_of(REPORT_EVERY),
        "{held:?}"
    );
    assert_eq!((held.actors, held.in_stream), (1, 0));
    assert!(learner.poll().unwrap().is_empty(), "an episode while held");
    // Free to go on within its episode, not to start another: it ends this one and waits.
    learner
        .publish_limits(held.acting, held.acting, 501)
        .unwrap();
    let received = next_episode(&mut learner, Duration::from_secs(120));
    assert_eq!(received.episode.len(), 500);
    // The send took its progress report with it, in the same transaction, and the episode
    // taken in is no longer in the stream.
    std::thread::sleep(Duration::from_millis(500));
    assert_eq!(learner.in_flight().unwrap(), InFlight::default());
    learner.finish().unwrap();
    assert!(wait_exit(&mut child, Duration::from_secs(60)).success());
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Every episode in a run's train.csv whole (500 steps) and counted once: the step column
/// grows by exactly 500 per row until the run's `last_step` caps it, and no return repeats.
fn assert_whole_episodes_counted_once(h: &[String], rows: &[Vec<String>], last_step: f64) {
    let lengths = column(h, rows, "episode_length");
    assert!(lengths.iter().all(|&l| l == 500.0), "{lengths:?}");
    let steps = column(h, rows, "step");
    for (k, w) in steps.windows(2).enumerate() {
        assert!(
            w[1] == (w[0] + 500.0).min(last_step),
            "row {}: steps {} then {}",
            k + 1,
            w[0],
            w[1]
        );
    }
    let returns = column(h, rows, "episode_return");
    let distinct: std::collections::BTreeSet<u64> = returns.iter().map(|r| r.to_bits()).collect();
    assert_eq!(
        distinct.len(),
        returns.len(),
        "an episode appears twice: {returns:?}"
    );
}

/// A learner of a short state run with only remote actors (`--actors 0 --broker url`): small
/// networks, evaluations and checkpoints every `eval_every` / `checkpoint_every` frames,
/// stderr to `log`.
fn state_learner(
    url: &str,
    runs: &Path,
    frames: u64,
    eval_every: u64,
    checkpoint_every: u64,
    extra: &[&str],
    log: &Path,
) -> Child {
    let mut cmd = trainer();
    cmd.args(["train", "--task", "cartpole_balance", "--obs", "state"])
        .args(["--frames", &frames.to_string(), "--actors", "0"])
        .args(["--broker", url, "--no-progress"])
        .arg("--runs-dir")
        .arg(runs)
        .args(extra);
    for set in [
        "seed_frames=2000".to_string(),
        format!("eval_every_frames={eval_every}"),
        "eval_episodes=1".into(),
        "batch_size=32".into(),
        "hidden_dim=64".into(),
        "save_gif=false".into(),
        "replay_capacity=20000".into(),
        "actor_sync_every=5".into(),
        format!("checkpoint_every_frames={checkpoint_every}"),
    ] {
        cmd.args(["--set", &set]);
    }
    cmd.stdout(Stdio::null())
        .stderr(std::fs::File::create(log).unwrap())
        .spawn()
        .expect("trainer train starts")
}

fn train_rows(runs: &Path) -> usize {
    common::only_run(runs, "cartpole_balance")
        .map(|d| d.join("train.csv"))
        .filter(|p| p.exists())
        .map(|p| read_csv(&p).1.len())
        .unwrap_or(0)
}

fn wait_rows(runs: &Path, rows: usize, learner: &mut Child) {
    let start = Instant::now();
    while train_rows(runs) < rows {
        assert!(
            learner.try_wait().unwrap().is_none(),
            "the learner stopped early"
        );
        assert!(
            start.elapsed() < Duration::from_secs(600),
            "stuck below {rows} episodes"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

#[test]
fn a_pixel_run_goes_through_its_seed_phase_and_first_updates_with_a_runtime_actor() {
    let server = RedisServer::start("pixel-run", None);
    let runs = scratch("broker-pixels");
    let url = server.url();
    let mut learner = trainer()
        .args(["train", "--task", "cartpole_swingup", "--obs", "pixels"])
        .args([
            "--frames",
            "2400",
            "--actors",
            "0",
            "--broker",
            &url,
            "--no-progress",
        ])
        .arg("--runs-dir")
        .arg(&*runs)
        .args([
            "--set",
            "seed_frames=800",
            "--set",
            "eval_every_frames=2400",
        ])
        .args(["--set", "eval_episodes=1", "--set", "save_gif=false"])
        .args(common::TINY_PIXEL_AGENT)
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(runs.join("learner.log")).unwrap())
        .spawn()
        .expect("trainer train starts");
    let actor_log = runs.join("actor.log");
    let mut a = actor(&url, &actor_log, &[]);
    let status = wait_exit(&mut learner, Duration::from_secs(600));
    let learner_text = std::fs::read_to_string(runs.join("learner.log")).unwrap();
    assert!(status.success(), "{learner_text}");
    assert!(wait_exit(&mut a, Duration::from_secs(120)).success());
    let dir = common::only_run(&runs, "cartpole_swingup").expect("the run");
    let c = trainer::checkpoint::load(&dir.join("checkpoint.d3rq"))
        .unwrap()
        .state;
    assert!(c.counters.updates > 0, "the learner trained on its frames");
    // Episodes after the seed phase (400 steps) acted with a policy the learner had trained
    // and published (version 1 is the untrained one of the run's start).
    let text = std::fs::read_to_string(&actor_log).unwrap();
    let versions: Vec<u64> = text
        .lines()
        .filter_map(|l| l.split("policy v").nth(1))
        .filter_map(|rest| rest.split(',').next()?.parse().ok())
        .collect();
    assert!(versions.len() >= 2, "{text}");
    assert!(versions.iter().any(|&v| v > 1), "{versions:?}\n{text}");
    let (h, rows) = read_csv(&dir.join("train.csv"));
    let returns = column(&h, &rows, "episode_return");
    assert!(
        returns.iter().all(|r| r.is_finite() && *r >= 0.0),
        "{returns:?}"
    );
}

#[test]
fn a_learner_and_remote_actors_survive_a_killed_actor_and_a_broker_restart() {
    let mut server = RedisServer::start("faults", Some("pw"));
    let runs = scratch("broker-faults");
    let url = server.url();
    let learner_log = runs.join("learner.log");
    let mut learner = state_learner(&url, &runs, 16000, 8000, 4000, &[], &learner_log);
    let mut a = actor(&url, &runs.join("a.log"), &[]);
    let mut b = actor(&url, &runs.join("b.log"), &[]);
    wait_rows(&runs, 2, &mut learner);
    a.kill().unwrap(); // SIGKILL, whatever it was doing
    a.wait().unwrap();
    let mut c = actor(&url, &runs.join("c.log"), &[]);
    // A stranger's message in the run's stream is dropped with its reason.
    let run = std::fs::read_to_string(&learner_log)
        .unwrap()
        .lines()
        .find_map(|l| {
            let run = l.split(": run ").nth(1)?.split(" — ").next()?;
            run.starts_with("cartpole_balance/")
                .then(|| run.to_string())
        })
        .expect("the learner names its broker run");
    redis::cmd("XADD")
        .arg(format!("d3rq:run:{run}:episodes"))
        .arg("*")
        .arg("e")
        .arg(b"not an episode".as_slice())
        .exec(&mut server.connection())
        .unwrap();
    wait_rows(&runs, 6, &mut learner);
    let before_restart = train_rows(&runs);
    server.restart();
    let status = wait_exit(&mut learner, Duration::from_secs(900));
    let log = std::fs::read_to_string(&learner_log).unwrap();
    assert!(status.success(), "learner failed:\n{log}");
    for child in [&mut b, &mut c] {
        assert!(wait_exit(child, Duration::from_secs(120)).success());
    }
    assert!(log.contains("reconnected after"), "{log}");
    assert!(log.contains("not a d3rq episode message"), "{log}");
    assert!(!log.contains(":pw@"), "the password is not printed");

    let dir = common::only_run(&runs, "cartpole_balance").unwrap();
    let (h, rows) = read_csv(&dir.join("train.csv"));
    assert!(
        rows.len() > before_restart,
        "episodes after the broker restart"
    );
    let actors: std::collections::BTreeSet<String> = rows
        .iter()
        .map(|r| r[h.iter().position(|c| c == "actor").unwrap()].clone())
        .collect();
    assert!(
        actors.len() >= 2 && actors.iter().all(|a| a.starts_with("remote-")),
        "{actors:?}"
    );
    assert_whole_episodes_counted_once(&h, &rows, 8000.0);
    let steps = column(&h, &rows, "step");
    let ckpt = trainer::checkpoint::load(&dir.join("checkpoint.d3rq"))
        .unwrap()
        .state;
    assert_eq!(ckpt.counters.global_step, 8000);
    assert_eq!(ckpt.counters.global_episode as usize, rows.len());
    assert!(ckpt.broker.is_some_and(|c| c.run == run));
    // The update-to-data ratio, one update per 2 steps counted from when the replay first
    // held the seed steps (step 1000): the steps counted are those taken in and those of the
    // remote episodes in progress (at most one per actor that reported one: a, b, c), so at
    // any episode the learner is never ahead of the steps taken in plus three episodes...
    let updates = column(&h, &rows, "updates");
    for (u, s) in updates.iter().zip(&steps) {
        assert!(
            *u <= ((s + 1500.0 - 1000.0).max(0.0) / 2.0).floor() + 1.0,
            "{u} updates at step {s}"
        );
    }
    // ...and never far behind: it updates while the episodes are acted, the actors held to
    // the ratio within their episodes, and the run's last steps get their updates before it
    // stops. The ratio starts once the replay holds the seed steps, counted with the steps in
    // progress: actors start episodes only below them, and an episode started just below runs
    // to its end (one per actor: 1500 steps), and the actor killed in its seed-phase episode
    // counted up to 500 steps it never sent, so as late as step 2500 of 8000: at least 2751
    // updates (2611 and 2867 were seen before the last steps' updates and with them, under
    // the suite's load).
    let updates = ckpt.counters.updates;
    assert!(
        (2751..=3501).contains(&updates),
        "{updates} updates for 8000 steps"
    );
    let evals = read_csv(&dir.join("eval.csv")).1;
    assert!(evals.len() >= 2, "evaluations on the learner");
    std::fs::remove_dir_all(&runs).unwrap();
}

#[test]
fn a_learner_killed_and_resumed_neither_loses_nor_rereads_episodes() {
    let server = RedisServer::start("resume", None);
    let runs = scratch("broker-resume");
    let url = server.url();
    let mut learner = state_learner(
        &url,
        &runs,
        12000,
        6000,
        2000,
        &["--save-replay"],
        &runs.join("first.log"),
    );
    let mut a = actor(&url, &runs.join("a.log"), &[]);
    let mut b = actor(&url, &runs.join("b.log"), &[]);
    // Killed with episodes taken after its last checkpoint (they must be taken again).
    let start = Instant::now();
    loop {
        let dir = common::only_run(&runs, "cartpole_balance");
        let ckpt = dir.as_ref().map(|d| d.join("checkpoint.d3rq"));
        let at_ckpt = ckpt
            .filter(|c| c.exists())
            .and_then(|c| trainer::checkpoint::load(&c).ok())
            .map(|c| c.state.counters.global_episode as usize);
        if at_ckpt.is_some_and(|n| train_rows(&runs) > n) {
            break;
        }
        assert!(
            learner.try_wait().unwrap().is_none(),
            "the learner stopped early"
        );
        assert!(
            start.elapsed() < Duration::from_secs(600),
            "no checkpoint with rows after it"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    learner.kill().unwrap();
    learner.wait().unwrap();
    let dir = common::only_run(&runs, "cartpole_balance").unwrap();
    let out = trainer()
        .args(["train", "--no-progress", "--broker", &url])
        .arg("--resume")
        .arg(&dir)
        .output()
        .unwrap();
    let log = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "resume failed:\n{log}");
    assert!(log.contains("resumed at frame"), "{log}");
    for child in [&mut a, &mut b] {
        assert!(wait_exit(child, Duration::from_secs(120)).success());
    }
    let (h, rows) = read_csv(&dir.join("train.csv"));
    assert_whole_episodes_counted_once(&h, &rows, 6000.0);
    let ckpt = trainer::checkpoint::load(&dir.join("checkpoint.d3rq"))
        .unwrap()
        .state;
    assert_eq!(ckpt.counters.resumes, 1);
    assert_eq!(ckpt.counters.global_step, 6000);
    assert_eq!(ckpt.counters.global_episode as usize, rows.len());
    std::fs::remove_dir_all(&runs).unwrap();
}
