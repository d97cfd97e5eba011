//! `trainer export`: a run's policy (encoder + actor mean) as an ONNX file for the runtime.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::Args;

use trainer::export::{export_policy_with, load_source, ExportOptions};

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
    /// Observations on which the file is compared with libtorch before it is put in place.
    #[arg(long, default_value_t = 16)]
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
    let source = load_source(args.run.as_deref(), args.checkpoint.as_deref())
        .context("reading the policy to export")?;
    let options = ExportOptions {
        check_observations: args.check_observations.max(1),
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
