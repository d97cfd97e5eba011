//! Bakes libtorch's library directory into the trainer's binaries and tests as an rpath, so they
//! run without `LD_LIBRARY_PATH`. torch-sys (`links = "tch"`) exports that directory to dependent
//! build scripts as `DEP_TCH_LIBTORCH_LIB`.

use std::env;

/// Reads a variable that torch-sys must have exported, failing with the fix spelled out.
fn required_env(name: &str) -> String {
    match env::var(name) {
        Ok(value) if !value.is_empty() => value,
        _ => panic!(
            "{name} is not set: torch-sys did not report libtorch's lib directory. \
             Set LIBTORCH to the libtorch install (./scripts/setup prints it, e.g. \
             LIBTORCH=$PWD/.libtorch/torch) and rebuild."
        ),
    }
}

fn main() {
    let lib_dir = required_env("DEP_TCH_LIBTORCH_LIB");
    println!("cargo:rustc-link-arg=-Wl,-rpath,{lib_dir}");
    // The CUDA backend is loaded at run time (see src/device.rs), from the same directory.
    println!("cargo:rustc-env=D3RQ_LIBTORCH_LIB={lib_dir}");
    println!(
        "cargo:rustc-env=D3RQ_LIBTORCH_VERSION={}",
        libtorch_version(&lib_dir)
    );
    println!("cargo:rerun-if-env-changed=LIBTORCH");
}

/// The libtorch version: the Python package's `version.py` (PyPI wheel) or the C++
/// distribution's `build-version`, both one level above `lib/`.
fn libtorch_version(lib_dir: &str) -> String {
    let root = std::path::Path::new(lib_dir).join("..");
    if let Ok(text) = std::fs::read_to_string(root.join("version.py")) {
        for line in text.lines() {
            if let Some(v) = line.strip_prefix("__version__ = ") {
                return v.trim().trim_matches(|c| c == '\'' || c == '"').to_string();
            }
        }
    }
    std::fs::read_to_string(root.join("build-version"))
        .map(|v| v.trim().to_string())
        .unwrap_or_else(|_| "unknown".to_string())
}
