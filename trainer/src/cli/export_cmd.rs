//! `trainer export`: a run's policy (encoder + actor mean) as an ONNX file for the runtime.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::Args;

use trainer::binaries::stop_signals;
use trainer::export::{export_policy_with, load_source, ExportOptions, MAX_CHECK_OBSERVATIONS};
use trainer::fsio::{file_in_the_way, not_a_directory};

/// Options of `trainer export`.
#[derive(Debug, Args)]
pub struct ExportArgs {
    /// Run directory (runs/<task>/<stamp>_s<seed>); its last checkpoint is exported.
    #[arg(long, value_name = "RUN_DIR", required_unless_present = "checkpoint")]
    run: Option<PathBuf>,
    /// Export this checkpoint file instead of the run's last one.
    #[arg(long, value_name = "FILE")]
    checkpoint: Option<PathBuf>,
    /// Output file, e.g. models/cartpole_swingup.onnx.
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
    /// Observations on which the file is compared with libtorch before it is put in place
    /// (1 to 1000000).
    #[arg(long, default_value_t = 16, value_parser = check_count)]
    check_observations: usize,
}

/// Exports and prints what was written.
pub fn run(args: ExportArgs) -> Result<()> {
    if args.out.is_dir() {
        bail!(
            "--out {} is a directory; give a file name, e.g. {}/policy.onnx",
            args.out.display(),
            args.out.display()
        );
    }
    // Before anything is read: "File exists (os error 17)" said nothing of which path.
    if let Some(file) = file_in_the_way(&args.out) {
        bail!("--out {}: {}", args.out.display(), not_a_directory(&file));
    }
    // A signal ends the export at once; the file being checked goes with it.
    stop_signals::quit_on_signal("export")?;
    let source = load_source(args.run.as_deref(), args.checkpoint.as_deref())
        .context("reading the policy to export")?;
    let options = ExportOptions {
        check_observations: args.check_observations,
        ..ExportOptions::default()
    };
    let report = export_policy_with(&source.policy, &source.metadata, &args.out, &options)
        .with_context(|| format!("exporting {}", source.checkpoint.display()))?;
    let m = &source.metadata;
    println!(
        "wrote {} ({:.1} MB, {} nodes): {} {} policy, obs {:?}, {} actions, {} frames trained, last eval return {}",
        report.path.display(),
        report.bytes as f64 / 1e6,
        report.nodes,
        m.task,
        m.obs_kind,
        m.obs_shape,
        m.action_dim(),
        m.frames_trained,
        m.last_eval_return
            .map_or_else(|| "none".to_string(), |r| format!("{r:.1}")),
    );
    println!(
        "checked: runtime ({} engine) vs libtorch on {} observations, max |diff| {:.2e}",
        report.engine, report.checked, report.max_abs_diff
    );
    if let Some(why) = &report.native_unavailable {
        println!(
            "note: the runtime's native engine does not cover this graph ({why}); it runs on tract"
        );
    }
    Ok(())
}

/// `--check-observations`: from 1 to [`MAX_CHECK_OBSERVATIONS`], refused before anything is
/// allocated.
fn check_count(s: &str) -> Result<usize, String> {
    let max = MAX_CHECK_OBSERVATIONS;
    match s.trim().parse::<usize>() {
        Ok(n) if (1..=max).contains(&n) => Ok(n),
        _ => Err(format!(
            "`{s}` is not a count from 1 to {max}: each observation goes through the runtime \
             one at a time, and the default 16 already catches a wrong layer"
        )),
    }
}
