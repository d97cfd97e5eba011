//! `trainer-lab precision-check`: does a faster compute variant (by default the bf16 channels-last
//! encoder) learn as the f32 reference does?
//!
//! Three learners start from the same initial weights on the same replay of real pixel
//! episodes (random actions, as the seed phase collects them):
//! - the **reference** (f32) and the **candidate** (bf16) see the *same* batches, noise and
//!   augmentation, update for update;
//! - a second reference, **reseeded**, sees *other* batches drawn from the same replay.
//!
//! The reseeded learner measures how far ordinary SGD noise moves training; the candidate's
//! distance from the reference measures what the precision changes. If the candidate stays
//! closer to the reference than the reseeded learner does — in weights, and in actions, their
//! value and Q on held-out observations — the precision changes learning less than the choice
//! of batches does. Prints a table and a verdict, and writes the comparisons as CSV and PNG.

use std::path::PathBuf;
use std::time::Instant;
use trainer::obs_shape::ObsShape;

use anyhow::{ensure, Context, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use tch::{Device, Kind, Tensor};

use trainer::agent::{Agent, AgentSpec, Batch, UpdateValues};
use trainer::config::{Config, UserLayers};
use trainer::device;
use trainer::env::make_env;
use trainer::fsio::write_bytes_atomically;
use trainer::plot::{write_panels, Panel};
use trainer::replay::{Episode, Replay};
use trainer::rng::Rng;

use super::bench_update::parse_variant;

/// Options of the check.
#[derive(Debug, Args)]
pub struct PrecisionArgs {
    /// DMC task whose pixel episodes fill the replay.
    #[arg(long, default_value = "cartpole_swingup")]
    task: String,
    /// Episodes of uniformly random actions collected into the replay.
    #[arg(long, default_value_t = 8, value_parser = trainer::binaries::bounded::count(1, 10_000))]
    episodes: usize,
    /// Updates of each learner.
    #[arg(long, default_value_t = 400, value_parser = trainer::binaries::bounded::count(1, 1_000_000))]
    updates: usize,
    /// Compare the learners every this many updates.
    #[arg(long, default_value_t = 25, value_parser = trainer::binaries::bounded::count(1, 1_000_000))]
    every: usize,
    /// Batch size.
    #[arg(long, default_value_t = 256, value_parser = trainer::binaries::bounded::count(1, 65_536))]
    batch: usize,
    /// Reference variant (as bench-update names them: f32, bf16, f32-cl, bf16-cl, f32-native, bf16-native, +mlp16).
    #[arg(long, default_value = "f32-cl")]
    reference: String,
    /// Candidate variant.
    #[arg(long, default_value = "bf16-cl")]
    candidate: String,
    /// Seed of the initial weights, the episodes and the batch streams.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// libtorch intra-op threads (0: libtorch's default).
    #[arg(long, default_value_t = 0, value_parser = trainer::binaries::bounded::threads())]
    threads: usize,
    /// Where the comparison is written as CSV.
    #[arg(long, default_value = "precision_check.csv")]
    csv: PathBuf,
}

/// One learner of the check.
struct Learner {
    agent: Agent,
    channels_last: bool,
    /// Mean of the update values since the last comparison.
    sum: UpdateValues,
    count: usize,
    ms: Vec<f64>,
}

impl Learner {
    fn new(spec: AgentSpec, seed: u64) -> Self {
        tch::manual_seed(seed as i64);
        Self {
            agent: Agent::new(spec, Device::Cpu),
            channels_last: spec.channels_last,
            sum: UpdateValues::default(),
            count: 0,
            ms: Vec::new(),
        }
    }

    fn update(&mut self, host: &trainer::replay::HostBatch, std: f64) -> Result<()> {
        let batch = Batch::from_host(host, Device::Cpu, self.channels_last)?;
        let t0 = Instant::now();
        let v = self.agent.update(&batch, std)?.values()?;
        self.ms.push(t0.elapsed().as_secs_f64() * 1e3);
        ensure!(
            v.critic_loss.is_finite() && v.actor_loss.is_finite(),
            "a learner diverged (critic loss {}, actor loss {})",
            v.critic_loss,
            v.actor_loss
        );
        self.sum.critic_loss += v.critic_loss;
        self.sum.actor_loss += v.actor_loss;
        self.sum.q_mean += v.q_mean;
        self.count += 1;
        Ok(())
    }

    /// Window means of (critic loss, actor loss, Q), and a fresh window.
    fn take_means(&mut self) -> (f64, f64, f64) {
        let n = self.count.max(1) as f64;
        let m = (
            self.sum.critic_loss / n,
            self.sum.actor_loss / n,
            self.sum.q_mean / n,
        );
        self.sum = UpdateValues::default();
        self.count = 0;
        m
    }

    /// Every learned weight (encoder, actor, critic; not the target copy, not Adam's moments),
    /// flattened in a fixed order.
    fn weights(&self) -> Tensor {
        let flat: Vec<Tensor> = self
            .agent
            .state_tensors()
            .into_iter()
            .filter(|(name, _)| {
                name.starts_with("encoder.")
                    || name.starts_with("actor.")
                    || name.starts_with("critic.")
            })
            .map(|(_, t)| t.detach().to_kind(Kind::Float).reshape([-1]))
            .collect();
        Tensor::cat(&flat, 0)
    }
}

/// Mean |x − y| of two tensors.
fn mean_abs_diff(x: &Tensor, y: &Tensor) -> Result<f64> {
    Ok((x - y).abs().mean(Kind::Float).f_double_value(&[])?)
}

/// Fills a replay with `episodes` episodes of uniformly random actions; also gives the
/// environment's observation shape and action size.
pub(super) fn collect(
    config: &Config,
    episodes: usize,
    seed: u64,
) -> Result<(Replay, ObsShape, usize)> {
    let mut env = make_env(config, false).context("building the pixel environment")?;
    let layout = env.obs_shape();
    let action_dim = env.action_dim();
    let mut replay = Replay::new(
        layout,
        action_dim,
        episodes * 1100,
        config.nstep,
        config.discount as f32,
    );
    let mut rng = Rng::new(seed ^ 0x5eed);
    let mut episode = Episode::new(layout, action_dim);
    let mut action = vec![0f32; action_dim];
    let bar = ProgressBar::new(episodes as u64).with_style(
        ProgressStyle::with_template("collecting {pos}/{len} random episodes {bar:30} {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    for e in 0..episodes {
        env.reset(Some(
            (seed as u32).wrapping_mul(1000).wrapping_add(e as u32),
        ))?;
        episode.start(env.replay_obs())?;
        loop {
            for a in action.iter_mut() {
                *a = rng.uniform() as f32 * 2.0 - 1.0;
            }
            let step = match env.step(&action) {
                Ok(step) => step,
                // As in training: a physics error ends the episode where it stands.
                Err(e) if e.is_physics() => break,
                Err(e) => return Err(e.into()),
            };
            episode.push(&action, step.reward, step.discount, env.replay_obs())?;
            if step.last {
                break;
            }
        }
        replay.add_episode(&episode)?;
        bar.inc(1);
    }
    bar.finish_and_clear();
    Ok((replay, env.obs_shape(), action_dim))
}

/// What each comparison measures, as (panel title, index of the candidate's value; the other
/// batches' value follows it).
const MEASURES: [(&str, usize); 4] = [
    ("weight distance / distance moved", 0),
    ("held-out mean |action difference|", 2),
    ("held-out |value of the action difference|", 4),
    ("held-out mean |Q difference|", 6),
];

/// One comparison: the update and the eight distances (candidate, other batches) × 4.
type Comparison = (usize, [f64; 8]);

/// The comparisons so far as a PNG beside the CSV (same name, `.png`).
fn write_plot(args: &PrecisionArgs, task: &str, summary: &[Comparison]) -> Result<()> {
    let candidate = format!("{}, same batches", args.candidate);
    let other = format!("{}, other batches", args.reference);
    let panels: Vec<Panel> = MEASURES
        .iter()
        .map(|&(title, k)| {
            let points = |j: usize| summary.iter().map(|(i, r)| (*i as f64, r[j])).collect();
            Panel {
                title,
                series: vec![
                    (candidate.as_str(), points(k)),
                    (other.as_str(), points(k + 1)),
                ],
            }
        })
        .collect();
    let title = format!(
        "{task}: distance from the {} learner (lower = closer)",
        args.reference
    );
    write_panels(&args.csv.with_extension("png"), &title, "update", &panels)?;
    Ok(())
}

/// Runs the check and prints the table.
pub fn run(args: PrecisionArgs) -> Result<()> {
    // A signal ends it at once; the file being written goes with it.
    trainer::binaries::stop_signals::quit_on_signal("precision-check")?;
    ensure!(
        args.every > 0 && args.updates > 0,
        "--updates and --every must be positive"
    );
    let layers = UserLayers {
        sets: vec![
            format!("task={}", args.task),
            "obs=pixels".into(),
            format!("batch_size={}", args.batch),
        ],
        ..Default::default()
    };
    let config = Config::resolve(&layers)?;
    // Both variant names before the minutes of collecting episodes.
    parse_variant(&args.reference).context("--reference")?;
    parse_variant(&args.candidate).context("--candidate")?;
    device::set_threads(args.threads);
    let (replay, obs_shape, action_dim) = collect(&config, args.episodes, args.seed)?;
    let base = AgentSpec::from_config(&config, obs_shape, action_dim);
    let spec_of = |variant: &str| -> Result<AgentSpec> {
        let v = parse_variant(variant)?;
        Ok(AgentSpec {
            precision: v.precision,
            channels_last: v.channels_last,
            mlp_precision: v.mlp_precision,
            native_convs: v.native_convs,
            ..base
        })
    };
    let reference_spec = spec_of(&args.reference)?;
    let candidate_spec = spec_of(&args.candidate)?;
    let mut reference = Learner::new(reference_spec, args.seed);
    let mut candidate = Learner::new(candidate_spec, args.seed);
    let mut reseeded = Learner::new(reference_spec, args.seed);
    let start = reference.weights();
    ensure!(
        mean_abs_diff(&start, &candidate.weights())? == 0.0
            && mean_abs_diff(&start, &reseeded.weights())? == 0.0,
        "the learners did not start from identical weights"
    );

    // Held-out observations (unshifted) and their replay actions, where outputs are compared.
    let mut held_rng = Rng::new(args.seed ^ 0x401d);
    let held = Batch::from_host(
        &replay.sample(args.batch, false, &mut held_rng)?,
        Device::Cpu,
        false,
    )?;
    let schedule = config.schedule()?;
    let mut stream_a = Rng::new(args.seed.wrapping_mul(2).wrapping_add(1));
    let mut stream_b = Rng::new(args.seed.wrapping_mul(2).wrapping_add(2));

    // Rewritten whole (atomically) at each comparison, so a stopped check leaves a valid file.
    let mut csv = String::from(
        "update,ref_critic_loss,cand_critic_loss,reseed_critic_loss,ref_actor_loss,\
         cand_actor_loss,reseed_actor_loss,ref_q,cand_q,reseed_q,ref_moved,cand_weight_dist,\
         reseed_weight_dist,cand_action_diff,reseed_action_diff,cand_value_gap,reseed_value_gap,\
         ref_q_heldout,cand_q_diff,reseed_q_diff\n",
    );
    println!(
        "precision-check: {} | reference {} vs candidate {} (same batches) and reference on other \
         batches | {} random episodes ({} transitions), batch {}, {} updates, {} threads",
        config.task,
        args.reference,
        args.candidate,
        args.episodes,
        replay.len(),
        args.batch,
        args.updates,
        tch::get_num_threads()
    );
    println!(
        "| update | critic loss ref / cand / reseed | Q ref / cand / reseed | weights moved | \
         weight dist cand / reseed | action diff cand / reseed | value gap cand / reseed | \
         held-out Q diff cand / reseed |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    let bar = ProgressBar::new(args.updates as u64).with_style(
        ProgressStyle::with_template("{pos}/{len} updates {bar:30} {elapsed} ETA {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let mut summary: Vec<Comparison> = Vec::new();
    let mut plot_failed = false;
    for i in 1..=args.updates {
        let step = config.seed_steps() + 2 * i as u64;
        let std = schedule.value(step);
        let host_a = replay.sample(args.batch, true, &mut stream_a)?;
        let host_b = replay.sample(args.batch, true, &mut stream_b)?;
        reference.update(&host_a, std)?;
        candidate.update(&host_a, std)?;
        reseeded.update(&host_b, std)?;
        bar.inc(1);
        if i % args.every != 0 && i != args.updates {
            continue;
        }
        let w_ref = reference.weights();
        let moved = w_ref.dist(&start).f_double_value(&[])?;
        let cand_w = w_ref.dist(&candidate.weights()).f_double_value(&[])? / moved;
        let reseed_w = w_ref.dist(&reseeded.weights()).f_double_value(&[])? / moved;
        let mu = |l: &Learner| l.agent.policy.act_mean(&held.obs);
        let mu_ref = mu(&reference);
        let (mu_cand, mu_reseed) = (mu(&candidate), mu(&reseeded));
        let cand_a = mean_abs_diff(&mu_ref, &mu_cand)?;
        let reseed_a = mean_abs_diff(&mu_ref, &mu_reseed)?;
        // How differently the reference critic values the two actions (per observation, min
        // over heads): where Q is flat in the action, early on, even opposite actions are
        // worth the same.
        let value = |mu: &Tensor| reference.agent.q_values(&held.obs, mu).amin(0, false);
        let own_value = value(&mu_ref);
        let cand_gap = mean_abs_diff(&own_value, &value(&mu_cand))?;
        let reseed_gap = mean_abs_diff(&own_value, &value(&mu_reseed))?;
        let q = |l: &Learner| l.agent.q_values(&held.obs, &held.action);
        let q_ref = q(&reference);
        let q_scale = q_ref.abs().mean(Kind::Float).f_double_value(&[])?;
        let cand_q = mean_abs_diff(&q_ref, &q(&candidate))?;
        let reseed_q = mean_abs_diff(&q_ref, &q(&reseeded))?;
        let (rc, ra, rq) = reference.take_means();
        let (cc, ca, cq) = candidate.take_means();
        let (sc, sa, sq) = reseeded.take_means();
        let row = [
            rc, cc, sc, ra, ca, sa, rq, cq, sq, moved, cand_w, reseed_w, cand_a, reseed_a,
            cand_gap, reseed_gap, q_scale, cand_q, reseed_q,
        ];
        csv.push_str(&i.to_string());
        for v in row {
            csv.push_str(&format!(",{v:.6e}"));
        }
        csv.push('\n');
        write_bytes_atomically(&args.csv, csv.as_bytes())?;
        bar.suspend(|| {
            println!(
                "| {i} | {rc:.4} / {cc:.4} / {sc:.4} | {rq:.3} / {cq:.3} / {sq:.3} | {moved:.2} | \
                 {cand_w:.4} / {reseed_w:.4} | {cand_a:.4} / {reseed_a:.4} | {cand_gap:.4} / \
                 {reseed_gap:.4} | {cand_q:.4} / {reseed_q:.4} |"
            )
        });
        summary.push((
            i,
            [
                cand_w, reseed_w, cand_a, reseed_a, cand_gap, reseed_gap, cand_q, reseed_q,
            ],
        ));
        // A plot that cannot be drawn (no usable font, say) is not worth the check's result.
        if let Err(e) = write_plot(&args, &config.task, &summary) {
            if !plot_failed {
                bar.suspend(|| eprintln!("warning: no plot: {e:#}"));
                plot_failed = true;
            }
        }
    }
    bar.finish_and_clear();
    let median = |ms: &mut Vec<f64>| {
        ms.sort_by(f64::total_cmp);
        ms[ms.len() / 2]
    };
    let (ref_ms, cand_ms) = (median(&mut reference.ms), median(&mut candidate.ms));
    println!(
        "update median: reference {ref_ms:.0} ms, candidate {cand_ms:.0} ms ({:.2}× faster)",
        ref_ms / cand_ms
    );
    // Single comparisons are noisy (an early actor flips between ±1 under any perturbation),
    // so the verdict is over all comparisons: means, and how often the candidate was closer.
    let mut closer_everywhere = true;
    for (what, k) in MEASURES {
        let cand: Vec<f64> = summary.iter().map(|(_, r)| r[k]).collect();
        let other: Vec<f64> = summary.iter().map(|(_, r)| r[k + 1]).collect();
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
        let closer = cand.iter().zip(&other).filter(|(c, o)| c < o).count();
        closer_everywhere &= mean(&cand) < mean(&other);
        println!(
            "{what}: mean distance from the reference, candidate {:.4} vs other batches {:.4} \
             ({:.1}×); candidate closer in {closer} of {} comparisons",
            mean(&cand),
            mean(&other),
            mean(&other) / mean(&cand),
            summary.len()
        );
    }
    if !closer_everywhere {
        println!(
            "NOTE: on at least one measure the candidate moves the learner as far as a change of \
             batches does (within SGD noise, but not below it)"
        );
    }
    println!("wrote {}", args.csv.display());
    if !plot_failed {
        println!("wrote {}", args.csv.with_extension("png").display());
    }
    Ok(())
}
