//! `trainer report RUN_DIR...`: many runs with interval estimates (rliable's conventions):
//! per group and evaluation frame the mean, median and IQM with stratified-bootstrap 95 %
//! intervals, the performance profile and the probability of improvement at the last frame
//! all groups reached; Markdown on stdout, the IQM curves and the profiles as PNG, all of it
//! as CSV.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clap::Args;

use super::compare_cmd::print_report;
use trainer::compare::{load_reference, load_run};
use trainer::config::Config;
use trainer::fsio::write_bytes_atomically;
use trainer::plot::{write_bands, Axes, Band};
use trainer::report::stats::Bootstrap;
use trainer::report::{group_runs, reference_groups, report, table, Report, Run};
use trainer::run_dir::CONFIG_FILE;

/// Options of `trainer report`.
#[derive(Debug, Args)]
pub struct ReportArgs {
    /// Run directories (runs/<task>/<stamp>_s<seed>, shell globs such as
    /// 'runs/cartpole_balance/*'), or folders whose subfolders are runs (runs/cartpole_balance).
    #[arg(required = true, value_name = "RUN_DIR")]
    runs: Vec<PathBuf>,
    /// Group by these resolved-config keys only, comma-separated (default: the critic and every
    /// key whose value differs between the runs, seeds and run lengths aside).
    #[arg(long, value_delimiter = ',', value_name = "KEYS")]
    group_by: Vec<String>,
    /// A published curve CSV in DrQ-v2's format (agent, task, seed, frame, episode_reward),
    /// e.g. ../shared/peers/drqv2/curves/dmc_cartpole_balance.csv: its seeds of the runs'
    /// tasks form a reference group. May be given more than once.
    #[arg(long, value_name = "CSV")]
    reference: Vec<PathBuf>,
    /// Bootstrap resamples per interval.
    #[arg(long, default_value_t = 10_000, value_parser = trainer::binaries::bounded::count(2_000, 1_000_000))]
    resamples: usize,
    /// Seed of the resampling (the same seed, the same intervals).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// The IQM curves with their intervals (PNG); the performance profile goes beside it as
    /// NAME_profile.png.
    #[arg(long, default_value = "report.png")]
    out: PathBuf,
    /// Also write every estimate as CSV.
    #[arg(long, value_name = "FILE")]
    csv: Option<PathBuf>,
    /// Plot title (default: the tasks).
    #[arg(long)]
    title: Option<String>,
}

/// The run directories `paths` name: each a run, or a folder of runs.
fn run_dirs(paths: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let mut dirs = Vec::new();
    for path in paths {
        if path.join(CONFIG_FILE).exists() {
            dirs.push(path.clone());
            continue;
        }
        let inner: Vec<PathBuf> = std::fs::read_dir(path)
            .with_context(|| {
                format!(
                    "{} is neither a run directory nor a folder of runs",
                    path.display()
                )
            })?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.join(CONFIG_FILE).exists())
            .collect();
        if inner.is_empty() {
            bail!(
                "{} is not a run directory (no config.toml) and holds none: pass directories that \
                 `trainer train` made, e.g. runs/cartpole_balance/20261216_080000_s1, or their folder",
                path.display()
            );
        }
        dirs.extend(inner);
    }
    dirs.sort();
    dirs.dedup();
    Ok(dirs)
}

fn load(dir: &Path) -> Result<Run> {
    let config = Config::from_file(&dir.join(CONFIG_FILE))
        .with_context(|| format!("reading {}", dir.join(CONFIG_FILE).display()))?;
    Ok(Run {
        config,
        curve: load_run(dir)?,
    })
}

/// Runs the report.
pub fn run(args: ReportArgs) -> Result<()> {
    // A signal ends it at once; a file being written goes with it.
    trainer::binaries::stop_signals::quit_on_signal("report")?;
    let mut runs = Vec::new();
    for dir in run_dirs(&args.runs)? {
        runs.push(load(&dir)?);
    }
    let mut tasks: Vec<String> = runs.iter().map(|r| r.config.task.clone()).collect();
    tasks.sort();
    tasks.dedup();
    let ours = group_runs(runs, &args.group_by)?;
    let mut references = Vec::new();
    for path in &args.reference {
        references.extend(load_reference(path, &tasks)?);
    }
    let bootstrap = Bootstrap {
        resamples: args.resamples,
        confidence: 0.95,
        seed: args.seed,
    };
    let r = report(ours, reference_groups(references), &bootstrap);
    let title = args.title.clone().unwrap_or_else(|| tasks.join(", "));
    let profile_path = profile_path(&args.out);
    draw(&r, &title, &args.out, &profile_path)?;

    let mut text = format!(
        "{} runs in {} groups ({}), {} bootstrap resamples (seed {})\n\n",
        r.groups
            .iter()
            .filter(|g| !g.reference)
            .map(|g| g.runs.len())
            .sum::<usize>(),
        r.groups.iter().filter(|g| !g.reference).count(),
        tasks.join(", "),
        args.resamples,
        args.seed
    );
    text.push_str(&table::markdown(&r, bootstrap.confidence));
    text.push_str(&format!(
        "\nwrote {} and {}\n",
        args.out.display(),
        profile_path.display()
    ));
    if let Some(path) = &args.csv {
        write_bytes_atomically(path, table::csv(&r).as_bytes())
            .with_context(|| format!("writing {}", path.display()))?;
        text.push_str(&format!("wrote {}\n", path.display()));
    }
    print_report(&text)
}

/// `report.png` → `report_profile.png`.
fn profile_path(out: &Path) -> PathBuf {
    let stem = out
        .file_stem()
        .map_or("report".into(), |s| s.to_string_lossy());
    out.with_file_name(format!("{stem}_profile.png"))
}

/// The IQM curves and the performance profiles.
fn draw(r: &Report, title: &str, curves_path: &Path, profile_path: &Path) -> Result<()> {
    let curves: Vec<Band<'_>> = r
        .groups
        .iter()
        .zip(&r.curves)
        .map(|(g, curve)| Band {
            name: &g.name,
            points: curve
                .iter()
                .map(|p| {
                    let iqm = &p.estimates[2];
                    (p.frame, iqm.value, iqm.low, iqm.high)
                })
                .collect(),
            dashed: g.reference,
        })
        .collect();
    let max_frame = r
        .curves
        .iter()
        .flatten()
        .map(|p| p.frame)
        .max()
        .unwrap_or(0);
    let axes = Axes {
        title,
        x: "frames",
        y: "evaluation return (IQM, 95 % stratified-bootstrap CI)",
    };
    write_bands(curves_path, &axes, &curves, max_frame)
        .with_context(|| format!("writing the plot {}", curves_path.display()))?;
    let profiles: Vec<Band<'_>> = r
        .groups
        .iter()
        .zip(&r.profiles)
        .map(|(g, profile)| Band {
            name: &g.name,
            points: r
                .taus
                .iter()
                .zip(profile)
                .map(|(&tau, e)| (tau as u64, e.value, e.low, e.high))
                .collect(),
            dashed: g.reference,
        })
        .collect();
    let profile_title = format!(
        "{title}: performance profile at {} frames",
        table::frame_label(r.last_frame)
    );
    let axes = Axes {
        title: &profile_title,
        x: "evaluation return τ",
        y: "fraction of runs above τ (95 % CI)",
    };
    let max_tau = r.taus.last().copied().unwrap_or(1000.0) as u64;
    write_bands(profile_path, &axes, &profiles, max_tau)
        .with_context(|| format!("writing the plot {}", profile_path.display()))
}
