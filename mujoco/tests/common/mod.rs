//! Helpers shared by the integration tests: where the golden data lives.
#![allow(dead_code)]

use std::path::PathBuf;

/// `../shared/dmc-reference`, next to the repository.
pub fn reference_dir() -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/dmc-reference");
    assert!(
        dir.is_dir(),
        "golden data not found at {}: the tests need ../shared/dmc-reference beside the repository",
        dir.display()
    );
    dir.canonicalize().unwrap()
}

/// dm_control's official XML folder.
pub fn official_xml_dir() -> PathBuf {
    reference_dir().join("xml")
}

/// Reads a JSON-lines file into values.
pub fn read_jsonl(path: &std::path::Path) -> Vec<serde_json::Value> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// A JSON array of numbers as f64s.
pub fn floats(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}
