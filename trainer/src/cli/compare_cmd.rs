//! `trainer compare RUN_DIR...`: overlay the evaluation curves of runs (mean ± std over the
//! seeds of each group: same task, critic and observation kind) beside a published reference,
//! print a table of returns at chosen frames, and write the plot (PNG) and the table (CSV).

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::Args;

use trainer::compare::{group, load_reference, load_run, table, Group};
use trainer::fsio::write_bytes_atomically;
use trainer::plot::{write_bands, Axes, Band};

/// Options of `trainer compare`.
#[derive(Debug, Args)]
pub struct CompareArgs {
    /// Run directories (runs/<task>/<stamp>_s<seed>); runs of one task, critic and observation
    /// kind form one group, drawn as mean ± std over their seeds.
    #[arg(required = true, value_name = "RUN_DIR")]
    runs: Vec<PathBuf>,
    /// The plot (PNG).
    #[arg(long, default_value = "compare.png")]
    out: PathBuf,
    /// Frames for the table, comma-separated (default: every 20k up to the longest run).
    #[arg(long, value_delimiter = ',', value_name = "FRAMES")]
    at: Vec<u64>,
    /// A published curve CSV in DrQ-v2's format (columns agent, task, seed, frame,
    /// episode_reward), e.g. ../shared/peers/drqv2/curves/dmc_cartpole_balance.csv; only rows
    /// of the runs' tasks are used. May be given more than once.
    #[arg(long, value_name = "CSV")]
    reference: Vec<PathBuf>,
    /// Draw up to this frame (default: the longest run's last evaluation; references are cut
    /// there).
    #[arg(long)]
    max_frame: Option<u64>,
    /// Also write the table as CSV (curve, seeds, frame, mean, std, n, interpolated).
    #[arg(long, value_name = "FILE")]
    csv: Option<PathBuf>,
    /// Plot title (default: the tasks).
    #[arg(long)]
    title: Option<String>,
}

/// Runs the comparison.
pub fn run(args: CompareArgs) -> Result<()> {
    if args.max_frame == Some(0) {
        bail!(
            "--max-frame 0 is not a usable frame limit: the plot spans frames 0 to the limit; give \
             a frame above 0 (e.g. --max-frame 100000), or leave it out to draw up to the longest \
             run's last evaluation"
        );
    }
    // A signal ends it at once; the plot or table being written goes with it.
    trainer::binaries::stop_signals::quit_on_signal("compare")?;
    let mut curves = Vec::with_capacity(args.runs.len());
    for dir in &args.runs {
        curves.push(load_run(dir)?);
    }
    let mut tasks: Vec<String> = curves.iter().map(|c| c.task.clone()).collect();
    tasks.sort();
    tasks.dedup();
    let mut groups = group(curves, false);
    let runs_last = groups.iter().map(Group::last_frame).max().unwrap_or(0);
    for path in &args.reference {
        groups.extend(group(load_reference(path, &tasks)?, true));
    }
    let max_frame = args.max_frame.unwrap_or(runs_last);
    if max_frame == 0 {
        bail!(
            "the runs have evaluated only at frame 0: nothing to draw yet; compare them once \
             they have evaluated later, or pass --max-frame FRAME (above 0) to draw up to it"
        );
    }
    let frames = if args.at.is_empty() {
        // Every 20k frames where some curve has data (a --max-frame beyond them only widens
        // the plot).
        let data_last = groups.iter().map(Group::last_frame).max().unwrap_or(0);
        (1..=max_frame.min(data_last) / 20_000)
            .map(|k| k * 20_000)
            .collect()
    } else {
        args.at.clone()
    };

    let bands: Vec<Band<'_>> = groups
        .iter()
        .map(|g| Band {
            name: &g.name,
            points: g
                .curve(max_frame)
                .into_iter()
                .map(|(f, s)| (f, s.mean, s.mean - s.std, s.mean + s.std))
                .collect(),
            dashed: g.reference,
        })
        .collect();
    let title = args.title.clone().unwrap_or_else(|| tasks.join(", "));
    let axes = Axes {
        title: &title,
        x: "frames",
        y: "evaluation return (mean ± std over seeds)",
    };
    write_bands(&args.out, &axes, &bands, max_frame)
        .with_context(|| format!("writing the plot {}", args.out.display()))?;

    let mut report = table::markdown(&groups, &frames);
    report.push_str(&format!("wrote {}\n", args.out.display()));
    if let Some(path) = &args.csv {
        write_bytes_atomically(path, table::csv(&groups, &frames).as_bytes())
            .with_context(|| format!("writing {}", path.display()))?;
        report.push_str(&format!("wrote {}\n", path.display()));
    }
    print_report(&report)
}

/// Prints `text` to stdout; a reader that closed the pipe early (`| head`) is not an error.
pub fn print_report(text: &str) -> Result<()> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(e.into()),
        _ => Ok(()),
    }
}
