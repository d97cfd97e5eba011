//! The policy versions the learner publishes: each is the ONNX that `trainer export` writes for
//! the learner's weights at that moment (what the runtime loads, so what acts in training is
//! what is deployed), framed with its version and a CRC. Not compressed: trained floats barely
//! shrink.

use serde::{Deserialize, Serialize};

use crate::error::WireError;
use crate::wire::{join_message, split_message};

const POLICY_MAGIC: &[u8; 8] = b"D3RQPOL\0";

/// Largest policy accepted (bytes): the default pixel policy is ≈ 12 MB; the bound keeps a
/// hostile header from making an actor allocate without limit.
pub const MAX_POLICY_BYTES: usize = 1 << 30;

#[derive(Debug, Serialize, Deserialize)]
struct Header {
    version: u64,
    bytes: usize,
    crc32: u32,
}

/// Frames the ONNX bytes `onnx` of policy version `version`.
pub fn encode_policy(version: u64, onnx: &[u8]) -> Vec<u8> {
    let header = Header {
        version,
        bytes: onnx.len(),
        crc32: crc32fast::hash(onnx),
    };
    // A struct of plain fields always serialises.
    let header = serde_json::to_vec(&header).unwrap_or_default();
    join_message(POLICY_MAGIC, &header, onnx)
}

/// Reads a published policy version back: its version and ONNX bytes (checked, not parsed:
/// the runtime parses them).
pub fn decode_policy(bytes: &[u8]) -> Result<(u64, &[u8]), WireError> {
    let (header, body) = split_message(bytes, POLICY_MAGIC, "policy")?;
    let header: Header = serde_json::from_slice(header)
        .map_err(|e| WireError::Corrupt(format!("policy header: {e}")))?;
    if header.bytes > MAX_POLICY_BYTES {
        return Err(WireError::Corrupt(format!(
            "a policy of {} bytes (at most {MAX_POLICY_BYTES})",
            header.bytes
        )));
    }
    if header.bytes != body.len() {
        return Err(WireError::Corrupt(format!(
            "{} policy bytes, the header declares {}",
            body.len(),
            header.bytes
        )));
    }
    if crc32fast::hash(body) != header.crc32 {
        return Err(WireError::Corrupt("policy CRC mismatch".into()));
    }
    Ok((header.version, body))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn policies_round_trip_and_damage_is_refused() {
        let onnx: Vec<u8> = (0..300u32).map(|i| (i * 7 % 251) as u8).collect();
        let bytes = encode_policy(7, &onnx);
        let (version, back) = decode_policy(&bytes).unwrap();
        assert_eq!(version, 7);
        assert_eq!(back, onnx.as_slice());
        for cut in 0..bytes.len() {
            assert!(decode_policy(&bytes[..cut]).is_err(), "cut at {cut}");
        }
        let mut flipped = bytes.clone();
        let last = flipped.len() - 1;
        flipped[last] ^= 1;
        assert!(decode_policy(&flipped).is_err());
    }
}
