//! `runtime run --follow BROKER_URL`: takes each policy version a learner publishes. A thread
//! beside the loop joins the learner's run on the broker as a remote actor does (without
//! acting for it), looks for a newer version every `--follow-every`, loads it with the run's
//! model options and offers it; the loop takes it at its next tick
//! ([`runtime::PolicyUpdater`]). While the broker is away the loop goes on with the version
//! it has and the thread reconnects; a version that cannot be loaded or has another contract
//! is reported and skipped.

use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant, SystemTime};

use acting::stop::StopRequest;
use actor::{ActorOptions, Follower};
use broker::link::{redact, Watch};
use runtime::PolicyUpdater;

use super::ModelArgs;

/// How long one wait for the broker (or for its run) lasts before it is reported and tried
/// again from the start.
const WAIT: Duration = Duration::from_secs(30);
/// The pause before joining again after the broker or the run went away.
const REJOIN_AFTER: Duration = Duration::from_secs(2);

/// The thread that follows the run; stopped and joined on drop (a wait for the broker ends
/// within 50 ms of the stop).
pub struct BrokerFollow {
    stop: StopRequest,
    thread: Option<JoinHandle<()>>,
}

/// Where to follow: the broker, the run, how often to look.
#[derive(Debug, Clone)]
pub struct FollowArgs {
    /// `redis://[user:password@]host:port/db`.
    pub url: String,
    /// The run id (default: the run started last).
    pub run: Option<String>,
    /// How often the published version is read.
    pub every: Duration,
}

impl BrokerFollow {
    /// Follows `follow`, offering each new version to `updater`, loaded as `model` says.
    pub fn start(
        follow: FollowArgs,
        model: ModelArgs,
        updater: PolicyUpdater,
    ) -> std::io::Result<BrokerFollow> {
        let stop = StopRequest::new();
        let stopped = stop.clone();
        let thread = std::thread::Builder::new()
            .name("policy-follow".into())
            .spawn(move || follow_run(&follow, &model, &updater, &stopped))?;
        Ok(BrokerFollow {
            stop,
            thread: Some(thread),
        })
    }
}

fn follow_run(follow: &FollowArgs, model: &ModelArgs, updater: &PolicyUpdater, stop: &StopRequest) {
    let shown = redact(&follow.url);
    let watch = Watch {
        stop: Some(stop.clone()),
        say: Some(Arc::new(|line: &str| eprintln!("--follow: {line}"))),
    };
    let options = ActorOptions {
        url: follow.url.clone(),
        run: follow.run.clone(),
        learner_timeout: WAIT,
        policy_every: follow.every,
    };
    while !stop.is_requested() {
        let mut follower = match Follower::join(&options, watch.clone(), &mut |m| {
            eprintln!("--follow: {m}")
        }) {
            Ok(f) => f,
            Err(e) => {
                if !stop.is_requested() {
                    eprintln!("--follow {shown}: {e} (the loop keeps its version; trying again)");
                }
                watch.sleep(REJOIN_AFTER);
                continue;
            }
        };
        eprintln!(
            "--follow: following run {} ({}) on {shown}",
            follower.run(),
            follower.task()
        );
        // The version last seen, taken or not: a refused one is not fetched again.
        let mut seen = updater.running_version();
        while !watch.sleep(follow.every) {
            updater.collect();
            match follower.newer(seen) {
                Ok(Some((version, onnx))) => {
                    seen = version;
                    offer(model, updater, version, &onnx);
                }
                Ok(None) => {}
                Err(e) => {
                    if !stop.is_requested() {
                        eprintln!(
                            "--follow {shown}: {e} (the loop keeps its version; joining again)"
                        );
                    }
                    break;
                }
            }
        }
    }
}

/// Loads and offers one published version, saying what became of it.
fn offer(model: &ModelArgs, updater: &PolicyUpdater, version: u64, onnx: &[u8]) {
    let started = Instant::now();
    let name = format!("policy version {version} from the broker");
    match model
        .load_bytes(onnx, &name)
        .and_then(|p| Ok(updater.offer(p, version)?))
    {
        Ok(()) => {
            let at = SystemTime::now()
                .duration_since(SystemTime::UNIX_EPOCH)
                .map_or(0.0, |d| d.as_secs_f64());
            eprintln!(
                "--follow: offered version {version} at {at:.6} ({} bytes, loaded and checked in {:.1} ms)",
                onnx.len(),
                started.elapsed().as_secs_f64() * 1e3
            );
        }
        Err(e) => eprintln!("--follow: version {version} not taken: {e:#}"),
    }
}

impl Drop for BrokerFollow {
    fn drop(&mut self) {
        self.stop.request();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
