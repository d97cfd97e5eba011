//! The policy weights the learner publishes: the names and shapes (JSON) then the values as
//! little-endian f32, with a CRC. Weights are not compressed: trained floats barely shrink.

use serde::{Deserialize, Serialize};

use crate::error::WireError;
use crate::wire::{join_message, split_message};

/// Policy weights as plain host data (shareable between threads and machines, unlike
/// tensors).
#[derive(Debug, Clone, PartialEq)]
pub struct HostWeights {
    /// `(name, shape, values)`, in the policy's order of named weights.
    pub tensors: Vec<(String, Vec<i64>, Vec<f32>)>,
}

const WEIGHTS_MAGIC: &[u8; 8] = b"D3RQWTS\0";

#[derive(Debug, Serialize, Deserialize)]
struct Header {
    version: u64,
    tensors: Vec<(String, Vec<i64>)>,
    values: usize,
    crc32: u32,
}

/// Encodes `weights`, published as `version`.
pub fn encode_weights(version: u64, weights: &HostWeights) -> Vec<u8> {
    let mut raw = Vec::new();
    for (_, _, values) in &weights.tensors {
        for v in values {
            raw.extend_from_slice(&v.to_le_bytes());
        }
    }
    let header = Header {
        version,
        tensors: weights
            .tensors
            .iter()
            .map(|(n, s, _)| (n.clone(), s.clone()))
            .collect(),
        values: raw.len() / 4,
        crc32: crc32fast::hash(&raw),
    };
    // A struct of plain fields always serialises.
    let header = serde_json::to_vec(&header).unwrap_or_default();
    join_message(WEIGHTS_MAGIC, &header, &raw)
}

/// Decodes published weights: their version and tensors.
pub fn decode_weights(bytes: &[u8]) -> Result<(u64, HostWeights), WireError> {
    let (header, body) = split_message(bytes, WEIGHTS_MAGIC, "weights")?;
    let header: Header = serde_json::from_slice(header)
        .map_err(|e| WireError::Corrupt(format!("weights header: {e}")))?;
    if header.values.checked_mul(4) != Some(body.len()) {
        return Err(WireError::Corrupt(format!(
            "{} weight bytes, the header declares {} values",
            body.len(),
            header.values
        )));
    }
    if crc32fast::hash(body) != header.crc32 {
        return Err(WireError::Corrupt("weights CRC mismatch".into()));
    }
    let mut values = body
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]));
    let mut tensors = Vec::with_capacity(header.tensors.len());
    let mut used = 0usize;
    for (name, shape) in header.tensors {
        let n = shape
            .iter()
            .try_fold(1usize, |acc, &d| {
                usize::try_from(d).ok().and_then(|d| acc.checked_mul(d))
            })
            .filter(|&n| used.checked_add(n).is_some_and(|u| u <= header.values))
            .ok_or_else(|| {
                WireError::Corrupt(format!("tensor {name}: shape {shape:?} does not fit"))
            })?;
        used += n;
        tensors.push((name, shape, values.by_ref().take(n).collect()));
    }
    if used != header.values {
        return Err(WireError::Corrupt(format!(
            "{} values, the tensors use {used}",
            header.values
        )));
    }
    Ok((header.version, HostWeights { tensors }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weights_round_trip_and_damage_is_refused() {
        let w = HostWeights {
            tensors: vec![
                (
                    "a.weight".into(),
                    vec![2, 3],
                    (0..6).map(|i| i as f32 * 0.5).collect(),
                ),
                ("a.bias".into(), vec![2], vec![-1.0, f32::EPSILON]),
            ],
        };
        let bytes = encode_weights(7, &w);
        let (version, back) = decode_weights(&bytes).unwrap();
        assert_eq!(version, 7);
        assert_eq!(back.tensors, w.tensors);
        for cut in 0..bytes.len() {
            assert!(decode_weights(&bytes[..cut]).is_err(), "cut at {cut}");
        }
        let mut flipped = bytes.clone();
        let last = flipped.len() - 1;
        flipped[last] ^= 1;
        assert!(decode_weights(&flipped).is_err());
    }
}
