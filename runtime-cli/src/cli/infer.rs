//! `runtime infer`: the policy's outputs for observations read from a raw file.

use super::ModelArgs;
use anyhow::{bail, Context};
use clap::ValueEnum;
use runtime::ElemType;
use std::io::{Read, Write};
use std::path::PathBuf;

/// Arguments of `runtime infer`.
#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(flatten)]
    model: ModelArgs,
    /// Raw observations: C order, the model's input shape without the batch dimension, one
    /// after another.
    #[arg(long)]
    obs: PathBuf,
    /// Number of observations to read.
    #[arg(long)]
    count: usize,
    /// Element type in the raw file: u8 (converted to float for float models) or f32
    /// (little-endian, float models only). Default: the model's input type, so a file of
    /// f32 state observations is read as floats without being told.
    #[arg(long, value_enum)]
    obs_type: Option<RawType>,
}

/// `--obs-type`.
#[derive(ValueEnum, Debug, Clone, Copy)]
enum RawType {
    U8,
    F32,
}

/// Runs the subcommand: reads one observation at a time (memory does not grow with
/// `--count`, and a stream such as `/dev/zero` is read only as far as needed).
pub fn run(args: Args) -> anyhow::Result<()> {
    if args.count == 0 {
        bail!("--count 0: nothing to infer; give the number of observations in --obs");
    }
    let mut policy = args.model.load()?;
    let per_obs = policy.info().obs_len();
    let obs_type = args.obs_type.unwrap_or(match policy.info().input_type {
        ElemType::U8 => RawType::U8,
        ElemType::F32 => RawType::F32,
    });
    let elem = match obs_type {
        RawType::U8 => 1,
        RawType::F32 => 4,
    };
    let shape = &policy.info().input_shape[1..];
    let obs_bytes = per_obs * elem;
    let need = args.count.checked_mul(obs_bytes).with_context(|| {
        format!(
            "--count {}: {} observations of shape {shape:?} ({obs_type:?}) are more bytes than this machine can address",
            args.count, args.count
        )
    })?;
    let mut file = std::fs::File::open(&args.obs)
        .with_context(|| format!("opening --obs {}", args.obs.display()))?;
    // A regular file's length is known: refuse a short one before reading it. (A stream,
    // whose length is not, fails at the observation where it ends.)
    let meta = file
        .metadata()
        .with_context(|| format!("reading {}", args.obs.display()))?;
    if meta.is_file() && meta.len() < need as u64 {
        bail!(
            "{} holds {} bytes but {} observations of shape {shape:?} ({obs_type:?}) need {need}",
            args.obs.display(),
            meta.len(),
            args.count,
        );
    }
    let mut raw = vec![0u8; obs_bytes];
    let mut floats = Vec::with_capacity(per_obs);
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    for i in 0..args.count {
        file.read_exact(&mut raw).with_context(|| {
            format!(
                "{} ends before observation {i} of {} ({obs_bytes} bytes each)",
                args.obs.display(),
                args.count
            )
        })?;
        let action = match obs_type {
            RawType::U8 => policy.act(&raw),
            RawType::F32 => {
                floats.clear();
                floats.extend(
                    raw.chunks_exact(4)
                        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])),
                );
                policy.act(&floats)
            }
        }
        .with_context(|| format!("observation {i}"))?;
        writeln!(out, "{}", serde_json::to_string(action)?)?;
    }
    Ok(())
}
