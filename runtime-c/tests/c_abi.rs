//! The C ABI: the committed header is what cbindgen generates from src/lib.rs, and a C
//! program compiled against it and linked with the cdylib reproduces onnxruntime's actions.

#[path = "../../runtime/tests/common/mod.rs"]
mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

fn crate_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn generated_header() -> String {
    let dir = crate_dir();
    let config =
        cbindgen::Config::from_file(dir.join("cbindgen.toml")).expect("read cbindgen.toml");
    let mut out = Vec::new();
    cbindgen::Builder::new()
        .with_config(config)
        .with_src(dir.join("src/lib.rs"))
        .generate()
        .expect("cbindgen generates the header")
        .write(&mut out);
    String::from_utf8(out).expect("header is UTF-8")
}

#[test]
fn c_header_is_current() {
    let path = crate_dir().join("include/d3rq_runtime.h");
    let fresh = generated_header();
    if std::env::var_os("D3RQ_BLESS").is_some() {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, &fresh).unwrap();
    }
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    assert!(
        committed == fresh,
        "{} is out of date with src/lib.rs: run `D3RQ_BLESS=1 cargo test -p runtime-c --test c_abi` and commit it",
        path.display()
    );
}

/// The cdylib cargo built beside this test binary (target/<profile>/deps/libd3rq_runtime.so).
fn cdylib() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let deps = exe.parent().unwrap();
    for dir in [deps, deps.parent().unwrap()] {
        let lib = dir.join("libd3rq_runtime.so");
        if lib.is_file() {
            return lib;
        }
    }
    panic!(
        "libd3rq_runtime.so not found beside {} (the crate builds a cdylib)",
        exe.display()
    );
}

/// Compiles `examples/c/{name}.c` against the header and the cdylib into `out/{name}`.
fn compile_c(out: &Path, name: &str, extra: &[&str]) -> PathBuf {
    let lib = cdylib();
    let exe = out.join(name);
    let source = crate_dir().join(format!("examples/c/{name}.c"));
    let status = Command::new(std::env::var("CC").unwrap_or_else(|_| "cc".into()))
        .arg("-std=c11")
        .arg("-D_POSIX_C_SOURCE=200809L")
        .arg("-Wall")
        .arg("-Werror")
        .arg("-O2")
        .arg("-I")
        .arg(crate_dir().join("include"))
        .arg(&source)
        .arg(&lib)
        .arg(format!("-Wl,-rpath,{}", lib.parent().unwrap().display()))
        .args(extra)
        .arg("-lm")
        .arg("-o")
        .arg(&exe)
        .status()
        .expect("run the C compiler (cc)");
    assert!(status.success(), "compiling {} failed", source.display());
    exe
}

#[test]
fn c_program_reproduces_onnxruntime() {
    let tmp = std::env::temp_dir().join(format!("d3rq-c-abi-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    let exe = compile_c(&tmp, "act_reference", &[]);
    let huge = tmp.join("huge.onnx");
    std::fs::write(&huge, huge_input_model()).unwrap();
    let dir = common::reference_dir();
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("manifest.json")).unwrap()).unwrap();
    for m in manifest.as_array().unwrap() {
        let f = |k: &str| dir.join(m[k].as_str().unwrap());
        let count = m["observations_shape"][0].as_u64().unwrap().to_string();
        let run = Command::new(&exe)
            .env("D3RQ_TEST_HUGE_MODEL", &huge)
            .arg(f("model"))
            .arg(f("observations"))
            .arg(&count)
            .arg(f("expected"))
            .output()
            .expect("run the C program");
        let stdout = String::from_utf8_lossy(&run.stdout);
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert!(
            run.status.success(),
            "{}: C program failed ({:?})\n{stdout}\n{stderr}",
            f("model").display(),
            run.status
        );
        assert!(stdout.contains("max abs difference"), "{stdout}");
        assert!(
            stdout.contains(": engine "),
            "the description line: {stdout}"
        );
    }
    // The comparison can fail: a tolerance of zero with a deliberately wrong expectation file
    // (the other model's outputs) must be reported as a mismatch, exit code 1.
    let a = &manifest[0];
    let b = &manifest[1];
    let wrong = Command::new(&exe)
        .arg(dir.join(a["model"].as_str().unwrap()))
        .arg(dir.join(a["observations"].as_str().unwrap()))
        .arg("1")
        .arg(dir.join(b["expected"].as_str().unwrap()))
        .arg("0")
        .status()
        .unwrap();
    assert_eq!(
        wrong.code(),
        Some(1),
        "a wrong expectation must fail the comparison"
    );
    let _ = std::fs::remove_dir_all(&tmp);
}

/// A state policy declaring `f32[1, 4000000000000]` (which aborted `d3rq_policy_load` with
/// a failed 16 TB allocation before the runtime bounded declared shapes).
fn huge_input_model() -> Vec<u8> {
    use prost::Message;
    use runtime::onnx_proto::{model, node, value_info};
    use tract_onnx::pb::tensor_proto::DataType;
    let m = model(
        17,
        vec![node("Relu", &["obs"], &["action"], vec![])],
        vec![],
        value_info("obs", DataType::Float, &[1, 4_000_000_000_000]),
        value_info("action", DataType::Float, &[1, 1]),
    );
    m.encode_to_vec()
}

/// The shipped pixel policy's path, for the C functions.
fn shipped_pixel_policy() -> std::ffi::CString {
    let path = crate_dir().join("../models/cartpole_balance_pixels.onnx");
    std::ffi::CString::new(path.to_str().unwrap()).unwrap()
}

#[test]
fn two_threads_per_observation_act_as_one_and_bad_requests_are_refused() {
    use d3rq_runtime::*;
    let model = shipped_pixel_policy();
    // SAFETY: valid NUL-terminated path, NULL task; the handles are used on this thread only,
    // buffers have the lengths given, and each handle is freed once.
    unsafe {
        let one = d3rq_policy_load(model.as_ptr(), std::ptr::null());
        let two = d3rq_policy_load(model.as_ptr(), std::ptr::null());
        assert!(!one.is_null() && !two.is_null());
        let error = || {
            std::ffi::CStr::from_ptr(d3rq_last_error())
                .to_string_lossy()
                .into_owned()
        };
        assert_eq!(
            d3rq_policy_set_intra_threads(std::ptr::null_mut(), 2),
            D3RQ_ERROR
        );
        assert!(error().contains("NULL"), "{}", error());
        assert_eq!(d3rq_policy_set_intra_threads(two, 0), D3RQ_ERROR);
        assert!(error().contains("0 threads"), "{}", error());
        let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
        if cpus >= 2 {
            assert_eq!(d3rq_policy_set_intra_threads(two, 2), D3RQ_OK);
            let line = std::ffi::CStr::from_ptr(d3rq_policy_describe(two)).to_string_lossy();
            assert!(line.ends_with(", 2 thread(s) per observation"), "{line}");
        }
        let n = d3rq_policy_obs_len(one);
        let obs: Vec<u8> = (0..n).map(|i| (i * 37 % 251) as u8).collect();
        let (mut a, mut b) = ([0f32; 1], [0f32; 1]);
        assert_eq!(
            d3rq_policy_act_u8(one, obs.as_ptr(), n, a.as_mut_ptr(), 1),
            D3RQ_OK
        );
        assert_eq!(
            d3rq_policy_act_u8(two, obs.as_ptr(), n, b.as_mut_ptr(), 1),
            D3RQ_OK
        );
        assert_eq!(a, b);
        d3rq_policy_free(one);
        d3rq_policy_free(two);
    }
}

#[test]
fn bf16_dense_weights_load_through_the_flag_act_close_to_f32_and_are_described() {
    use d3rq_runtime::*;
    let model = shipped_pixel_policy();
    // SAFETY: valid NUL-terminated path, NULL task; the handles are used on this thread only,
    // buffers have the lengths given, and each handle is freed once.
    unsafe {
        let f32_policy = d3rq_policy_load(model.as_ptr(), std::ptr::null());
        let bf16 = d3rq_policy_load_with(
            model.as_ptr(),
            std::ptr::null(),
            D3RQ_LOAD_BF16_DENSE_WEIGHTS,
        );
        assert!(!f32_policy.is_null() && !bf16.is_null());
        let refused = d3rq_policy_load_with(model.as_ptr(), std::ptr::null(), 6);
        assert!(refused.is_null());
        let error = std::ffi::CStr::from_ptr(d3rq_last_error()).to_string_lossy();
        assert!(error.contains("unknown load flags 0x6"), "{error}");
        let n = d3rq_policy_obs_len(f32_policy);
        let obs: Vec<u8> = (0..n).map(|i| (i * 37 % 251) as u8).collect();
        let (mut a, mut b) = ([0f32; 1], [0f32; 1]);
        assert_eq!(
            d3rq_policy_act_u8(f32_policy, obs.as_ptr(), n, a.as_mut_ptr(), 1),
            D3RQ_OK
        );
        assert_eq!(
            d3rq_policy_act_u8(bf16, obs.as_ptr(), n, b.as_mut_ptr(), 1),
            D3RQ_OK
        );
        assert!(
            (a[0] - b[0]).abs() <= runtime::BF16_TOLERANCE,
            "{a:?} {b:?}"
        );
        let describe = |p| {
            std::ffi::CStr::from_ptr(d3rq_policy_describe(p))
                .to_string_lossy()
                .into_owned()
        };
        let (f32_line, bf16_line) = (describe(f32_policy), describe(bf16));
        assert!(
            f32_line.starts_with("engine native, kernels ")
                && f32_line.ends_with(", dense weights f32, 1 thread(s) per observation"),
            "{f32_line}"
        );
        assert!(bf16_line.contains(", dense weights bf16, "), "{bf16_line}");
        assert_eq!(describe(std::ptr::null_mut()), "");
        d3rq_policy_free(f32_policy);
        d3rq_policy_free(bf16);
    }
}

#[test]
fn a_policy_loads_from_bytes_in_memory_and_acts_as_from_its_file() {
    use d3rq_runtime::*;
    let model = shipped_pixel_policy();
    let bytes = std::fs::read(model.to_str().unwrap()).unwrap();
    let name = std::ffi::CString::new("policy version 7").unwrap();
    let error = || {
        // SAFETY: d3rq_last_error returns a valid NUL-terminated string of this thread.
        unsafe { std::ffi::CStr::from_ptr(d3rq_last_error()) }
            .to_string_lossy()
            .into_owned()
    };
    // SAFETY: `bytes` holds `bytes.len()` readable bytes and outlives each call; the strings
    // are NUL-terminated or NULL; buffers have the lengths given; each handle is freed once.
    unsafe {
        let from_file = d3rq_policy_load(model.as_ptr(), std::ptr::null());
        let from_bytes = d3rq_policy_load_bytes(
            bytes.as_ptr(),
            bytes.len(),
            name.as_ptr(),
            std::ptr::null(),
            0,
        );
        assert!(!from_file.is_null() && !from_bytes.is_null(), "{}", error());
        let n = d3rq_policy_obs_len(from_bytes);
        assert_eq!(n, d3rq_policy_obs_len(from_file));
        let obs: Vec<u8> = (0..n).map(|i| (i * 13 % 251) as u8).collect();
        let (mut a, mut b) = ([0f32; 1], [0f32; 1]);
        assert_eq!(
            d3rq_policy_act_u8(from_file, obs.as_ptr(), n, a.as_mut_ptr(), 1),
            D3RQ_OK
        );
        assert_eq!(
            d3rq_policy_act_u8(from_bytes, obs.as_ptr(), n, b.as_mut_ptr(), 1),
            D3RQ_OK
        );
        assert_eq!(a, b);
        d3rq_policy_free(from_file);
        d3rq_policy_free(from_bytes);

        // Refused with the reason, and the name standing for the path.
        let null = d3rq_policy_load_bytes(std::ptr::null(), 10, name.as_ptr(), std::ptr::null(), 0);
        assert!(null.is_null());
        assert!(error().contains("bytes is NULL"), "{}", error());
        let torn = d3rq_policy_load_bytes(
            bytes.as_ptr(),
            bytes.len() / 2,
            name.as_ptr(),
            std::ptr::null(),
            0,
        );
        assert!(torn.is_null());
        assert!(error().contains("policy version 7"), "{}", error());
        let wrong_task = std::ffi::CString::new("walker_walk").unwrap();
        let other = d3rq_policy_load_bytes(
            bytes.as_ptr(),
            bytes.len(),
            std::ptr::null(),
            wrong_task.as_ptr(),
            0,
        );
        assert!(other.is_null());
        assert!(error().contains("walker_walk"), "{}", error());
        let flags = d3rq_policy_load_bytes(
            bytes.as_ptr(),
            bytes.len(),
            std::ptr::null(),
            std::ptr::null(),
            6,
        );
        assert!(flags.is_null());
        assert!(error().contains("unknown load flags 0x6"), "{}", error());
    }
}

#[test]
fn a_c_control_loop_takes_a_version_offered_from_a_loader_thread() {
    use common::onnx::{state_metadata, state_policy, write};
    let dir = common::onnx::scratch("c-abi-versions");
    let exe = compile_c(&dir, "swap_versions", &["-pthread"]);
    let model = |s: usize, w: f32| {
        state_policy(s, 2, w, Some(&state_metadata("cartpole_balance", s, 2)), s)
    };
    let running = write(&dir, "running.onnx", &model(5, 0.5));
    let next = write(&dir, "next.onnx", &model(5, -0.3));
    let other = write(&dir, "other.onnx", &model(6, 0.5));
    let out = Command::new(&exe)
        .args([&running, &next, &other])
        .output()
        .expect("run the C program");
    let (stdout, stderr) = (
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr),
    );
    assert!(out.status.success(), "{stdout}\n{stderr}");
    assert!(stdout.starts_with("ok: version 2 taken"), "{stdout}");
    // The program's checks can fail: the same file as "next" leaves nothing to tell apart, but
    // a refused offer must be reported (the same contract as the running one is not refused).
    let not_refused = Command::new(&exe)
        .args([&running, &next, &next])
        .output()
        .unwrap();
    assert_eq!(not_refused.status.code(), Some(1));
    assert!(
        String::from_utf8_lossy(&not_refused.stderr).contains("was not refused"),
        "{}",
        String::from_utf8_lossy(&not_refused.stderr)
    );
}
