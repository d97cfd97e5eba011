//! `runtime infer`: the policy's outputs for observations read from a raw file.

use super::ModelArgs;
use anyhow::{bail, Context};
use clap::ValueEnum;
use runtime::ElemType;
use std::io::Write;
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

/// Runs the subcommand.
pub fn run(args: Args) -> anyhow::Result<()> {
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
    let raw =
        std::fs::read(&args.obs).with_context(|| format!("reading {}", args.obs.display()))?;
    let need = args.count * per_obs * elem;
    if raw.len() < need {
        bail!(
            "{} holds {} bytes but {} observations of shape {:?} ({:?}) need {need}",
            args.obs.display(),
            raw.len(),
            args.count,
            &policy.info().input_shape[1..],
            obs_type
        );
    }
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    for i in 0..args.count {
        let bytes = &raw[i * per_obs * elem..(i + 1) * per_obs * elem];
        let action = match obs_type {
            RawType::U8 => policy.act(bytes),
            RawType::F32 => {
                let floats: Vec<f32> = bytes
                    .chunks_exact(4)
                    .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                    .collect();
                policy.act(&floats)
            }
        }
        .with_context(|| format!("observation {i}"))?;
        writeln!(out, "{}", serde_json::to_string(action)?)?;
    }
    Ok(())
}
