//! `D3RQ_RUNTIME_ISA` picks the native engine's kernel path (each one the CPU has gives the
//! same actions), `auto` does not choose the portable kernels (slower than tract), and a path
//! the CPU lacks or an unknown name is refused naming the setting.

// The runtime's test helpers (ONNX builders, scratch directories), shared with its own tests.
#[path = "../../runtime/tests/common/mod.rs"]
mod common;

use common::onnx::*;
use std::process::{Command, Output};

fn bench(model: &std::path::Path, isa: &str, extra: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_runtime"))
        .args(["bench", "--model", model.to_str().unwrap(), "--json"])
        .args(["--runs", "2000", "--seconds", "0.1"])
        .args(extra)
        .env("D3RQ_RUNTIME_ISA", isa)
        .env("RUST_BACKTRACE", "0")
        .output()
        .expect("runtime runs")
}

fn report(out: &Output) -> serde_json::Value {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("one JSON object")
}

fn cpu_has(isa: &str) -> bool {
    #[cfg(target_arch = "x86_64")]
    return match isa {
        "avx512" => is_x86_feature_detected!("avx512f"),
        "avx2" => is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma"),
        _ => true,
    };
    #[cfg(not(target_arch = "x86_64"))]
    return isa == "portable";
}

#[test]
fn each_available_path_is_used_when_asked_and_auto_skips_portable() {
    let dir = scratch("kernel-paths");
    let meta = state_metadata("cartpole_balance", 5, 1);
    let model = write(&dir, "lin.onnx", &state_policy(5, 1, 0.5, Some(&meta), 5));
    for isa in ["avx512", "avx2"] {
        let out = bench(&model, isa, &[]);
        if cpu_has(isa) {
            let r = report(&out);
            assert_eq!(r["engine"], "native");
            assert_eq!(r["kernels"], isa);
        } else {
            assert!(!out.status.success());
            let err = String::from_utf8_lossy(&out.stderr);
            assert!(
                err.contains("D3RQ_RUNTIME_ISA") && err.contains(isa),
                "{err}"
            );
        }
    }
    // auto: not the portable kernels; asked for by name they run.
    let r = report(&bench(&model, "portable", &[]));
    assert_eq!(r["engine"], "tract");
    assert!(r["kernels"].is_null());
    let r = report(&bench(&model, "portable", &["--engine", "native"]));
    assert_eq!(r["engine"], "native");
    assert_eq!(r["kernels"], "portable");
}

#[test]
fn an_unknown_path_is_refused_naming_the_setting() {
    let dir = scratch("kernel-paths-unknown");
    let meta = state_metadata("cartpole_balance", 5, 1);
    let model = write(&dir, "lin.onnx", &state_policy(5, 1, 0.5, Some(&meta), 5));
    let out = bench(&model, "sse9", &[]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("D3RQ_RUNTIME_ISA=sse9"), "{err}");
}
