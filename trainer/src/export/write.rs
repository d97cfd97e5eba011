//! Writing a policy file: build the model, write it beside its destination, check it through
//! the runtime against libtorch, and only then rename it into place (so neither a kill nor an
//! exporter bug leaves a bad file at the destination).

use std::io::Write;
use std::path::{Path, PathBuf};

use prost::Message;
use runtime::contract::PolicyMetadata;
use runtime::EngineKind;

use super::check::check_file;
use super::error::ExportError;
use super::policy_graph::policy_model;
use crate::agent::Policy;
use crate::fsio::{create_parent_dirs, sync_parent_dir, WriteError};
use crate::temp_file::TempPath;

/// How an export checks its file.
#[derive(Debug, Clone, PartialEq)]
pub struct ExportOptions {
    /// Pseudo-random observations compared between the runtime and libtorch.
    pub check_observations: usize,
    /// Largest |runtime − libtorch| accepted on any action element.
    pub tolerance: f32,
    /// Seed of the observations.
    pub seed: u64,
}

impl Default for ExportOptions {
    fn default() -> Self {
        // Random weights agree to ~1e-6; trained ones are larger, hence the margin. A wrong
        // layer is off by 1e-2 or more.
        ExportOptions {
            check_observations: 16,
            tolerance: 1e-4,
            seed: 0,
        }
    }
}

/// What an export wrote and how it checked.
#[derive(Debug, Clone, PartialEq)]
pub struct ExportReport {
    /// The file written.
    pub path: PathBuf,
    /// Its size in bytes.
    pub bytes: usize,
    /// Nodes in its graph.
    pub nodes: usize,
    /// Observations compared with libtorch.
    pub checked: usize,
    /// Largest |runtime − libtorch| seen.
    pub max_abs_diff: f32,
    /// The runtime engine the file loads on.
    pub engine: EngineKind,
    /// Why the runtime's native engine does not run it, if it does not.
    pub native_unavailable: Option<String>,
}

/// Exports `policy` (encoder + actor mean) with `metadata` to `path`, checked with the default
/// [`ExportOptions`].
pub fn export_policy(
    policy: &Policy,
    metadata: &PolicyMetadata,
    path: &Path,
) -> Result<ExportReport, ExportError> {
    export_policy_with(policy, metadata, path, &ExportOptions::default())
}

/// [`export_policy`] with explicit options.
pub fn export_policy_with(
    policy: &Policy,
    metadata: &PolicyMetadata,
    path: &Path,
    options: &ExportOptions,
) -> Result<ExportReport, ExportError> {
    let model = policy_model(policy, metadata)?;
    let nodes = model.graph.as_ref().map_or(0, |g| g.node.len());
    let bytes = model.encode_to_vec();
    // The file is checked where it was written, then renamed into place: a kill, a signal or
    // a failed check leaves nothing (the guard goes on every other path).
    let werr = |source| WriteError {
        path: path.to_path_buf(),
        source,
    };
    create_parent_dirs(path)?;
    let (staging, mut file) = TempPath::create_file_beside(path).map_err(werr)?;
    file.write_all(&bytes)
        .and_then(|()| file.sync_all())
        .map_err(werr)?;
    drop(file);
    let checked = check_file(
        policy,
        metadata,
        staging.path(),
        options.check_observations,
        options.seed,
    )
    .and_then(|a| {
        if a.max_abs_diff <= options.tolerance {
            Ok(a)
        } else {
            Err(format!(
                "its actions differ from libtorch's by up to {:e} on {} observations (tolerance {:e})",
                a.max_abs_diff, a.observations, options.tolerance
            ))
        }
    });
    let agreement = checked.map_err(|reason| ExportError::Verify {
        path: path.to_path_buf(),
        reason,
    })?;
    staging.persist(path).map_err(werr)?;
    sync_parent_dir(path);
    Ok(ExportReport {
        path: path.to_path_buf(),
        bytes: bytes.len(),
        nodes,
        checked: agreement.observations,
        max_abs_diff: agreement.max_abs_diff,
        engine: agreement.engine,
        native_unavailable: agreement.native_unavailable,
    })
}
