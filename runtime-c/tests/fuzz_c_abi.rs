//! Fuzzing the C ABI: sequences of calls decoded from mutated bytes (load good, garbage,
//! missing and non-UTF-8 paths with and without a task; load from bytes in memory, whole,
//! cut short or with a byte changed; act with NULL handles, NULL or short
//! or long observation buffers, NULL or short action buffers, the wrong element type; query;
//! free). Every call must return its error value with a message, never crash, and a failed
//! act must leave the caller's action buffer untouched. Buffers always have the length the
//! call is told (lying about a length is outside any C contract).

#[path = "../../runtime/tests/common/mod.rs"]
mod common;

use std::ffi::{c_char, CStr, CString};
use std::path::PathBuf;

use common::onnx::{scratch, state_metadata, state_policy, write};
use d3rq_runtime::*;
use fuzzkit::{Campaign, CappedAlloc, Outcome};

#[global_allocator]
static ALLOC: CappedAlloc = CappedAlloc::new(1 << 30);

struct Files {
    good: CString,
    good_bytes: Vec<u8>,
    garbage: CString,
    missing: CString,
    not_utf8: CString,
}

fn files(dir: &std::path::Path) -> Files {
    let meta = state_metadata("cartpole_swingup", 5, 1);
    let good = write(dir, "good.onnx", &state_policy(5, 1, 0.2, Some(&meta), 5));
    let garbage: PathBuf = dir.join("garbage.onnx");
    std::fs::write(&garbage, b"\x08\x01\x12\xff\xff\xff\xff\x0f not onnx").unwrap();
    let c = |p: &std::path::Path| CString::new(p.to_str().unwrap()).unwrap();
    Files {
        good_bytes: std::fs::read(&good).unwrap(),
        good: c(&good),
        garbage: c(&garbage),
        missing: c(&dir.join("missing.onnx")),
        not_utf8: CString::new(b"/tmp/\xff\xfe.onnx".to_vec()).unwrap(),
    }
}

fn last_error() -> String {
    // SAFETY: d3rq_last_error returns a NUL-terminated string valid until the next failing
    // call on this thread; it is copied at once.
    unsafe { CStr::from_ptr(d3rq_last_error()) }
        .to_string_lossy()
        .into_owned()
}

/// Runs the call sequence that `bytes` encode (3 bytes per call).
fn run_calls(files: &Files, bytes: &[u8]) -> Outcome {
    let mut handles: Vec<*mut D3rqPolicy> = Vec::new();
    let task_ok = CString::new("cartpole_swingup").unwrap();
    let task_other = CString::new("walker_walk").unwrap();
    for call in bytes.chunks(3) {
        let (op, a, b) = (
            call[0],
            *call.get(1).unwrap_or(&0),
            *call.get(2).unwrap_or(&0),
        );
        // Which handle: a live one, or NULL.
        let handle = if handles.is_empty() || a % 5 == 0 {
            std::ptr::null_mut()
        } else {
            handles[a as usize % handles.len()]
        };
        match op % 7 {
            0 => {
                let path: *const c_char = match a % 5 {
                    0 => files.good.as_ptr(),
                    1 => files.garbage.as_ptr(),
                    2 => files.missing.as_ptr(),
                    3 => files.not_utf8.as_ptr(),
                    _ => std::ptr::null(),
                };
                let task: *const c_char = match b % 3 {
                    0 => std::ptr::null(),
                    1 => task_ok.as_ptr(),
                    _ => task_other.as_ptr(),
                };
                // SAFETY: path and task are NULL or NUL-terminated strings alive for the call.
                let h = unsafe { d3rq_policy_load(path, task) };
                let should_load = a % 5 == 0 && b % 3 != 2;
                if h.is_null() {
                    if should_load {
                        panic!("the good file did not load: {}", last_error());
                    }
                    assert!(!last_error().is_empty(), "a failed load leaves a message");
                } else {
                    assert!(
                        should_load,
                        "a bad load (path {}, task {}) succeeded",
                        a % 5,
                        b % 3
                    );
                    handles.push(h);
                }
            }
            1 | 2 => {
                // Observation length around the right one (5), action room around 1.
                let obs_len = [0usize, 4, 5, 6, 4096][b as usize % 5];
                let action_len = [0usize, 1, 2][(b / 5) as usize % 3];
                let mut action = vec![f32::from_bits(0x7fc0_dead); action_len];
                let action_ptr = if a % 7 == 0 {
                    std::ptr::null_mut()
                } else {
                    action.as_mut_ptr()
                };
                let rc = if op % 7 == 1 {
                    let obs = vec![0.5f32; obs_len];
                    let obs_ptr = if b % 11 == 0 {
                        std::ptr::null()
                    } else {
                        obs.as_ptr()
                    };
                    // SAFETY: handle is NULL or live and unshared; obs_ptr is NULL or points
                    // to obs_len floats; action_ptr is NULL or points to action_len floats.
                    unsafe { d3rq_policy_act_f32(handle, obs_ptr, obs_len, action_ptr, action_len) }
                } else {
                    let obs = vec![7u8; obs_len];
                    let obs_ptr = if b % 11 == 0 {
                        std::ptr::null()
                    } else {
                        obs.as_ptr()
                    };
                    // SAFETY: as above, with obs_len bytes.
                    unsafe { d3rq_policy_act_u8(handle, obs_ptr, obs_len, action_ptr, action_len) }
                };
                // Bytes are accepted by float models too (converted), as documented.
                let valid = !handle.is_null()
                    && obs_len == 5
                    && b % 11 != 0
                    && a % 7 != 0
                    && action_len >= 1;
                match rc {
                    D3RQ_OK => {
                        assert!(valid, "act succeeded on a bad call (op {op} a {a} b {b})");
                        assert!(action[0].is_finite() && action[0].abs() <= 1.0);
                    }
                    D3RQ_ERROR => {
                        assert!(!valid, "a valid act failed: {}", last_error());
                        assert!(!last_error().is_empty(), "a failed act leaves a message");
                        assert!(
                            action.iter().all(|x| x.to_bits() == 0x7fc0_dead),
                            "a failed act wrote into the action buffer"
                        );
                    }
                    other => panic!("act returned {other}"),
                }
            }
            3 => {
                // SAFETY: handle is NULL or live.
                let (n, d, t) = unsafe {
                    (
                        d3rq_policy_obs_len(handle),
                        d3rq_policy_action_dim(handle),
                        d3rq_policy_input_is_u8(handle),
                    )
                };
                let want = if handle.is_null() {
                    (0, 0, -1)
                } else {
                    (5, 1, 0)
                };
                assert_eq!((n, d, t), want);
                // SAFETY: handle is NULL or live, and used by this thread only.
                let line = unsafe { CStr::from_ptr(d3rq_policy_describe(handle)) };
                assert_eq!(line.is_empty(), handle.is_null(), "{line:?}");
            }
            6 => {
                // The good file's bytes: whole (a % 4 == 0), cut at a fraction, or one byte
                // changed at a place b picks.
                let mut bytes = files.good_bytes.clone();
                match a % 4 {
                    0 => {}
                    1 => bytes.truncate(bytes.len() * b as usize / 256),
                    _ => {
                        let at = (b as usize * 7919 + a as usize) % bytes.len();
                        bytes[at] ^= 1 << (a % 8);
                    }
                }
                let whole = a % 4 == 0;
                // SAFETY: bytes holds bytes.len() readable bytes for the call; name and task
                // are NULL.
                let h = unsafe {
                    d3rq_policy_load_bytes(
                        bytes.as_ptr(),
                        bytes.len(),
                        std::ptr::null(),
                        std::ptr::null(),
                        0,
                    )
                };
                if h.is_null() {
                    assert!(!whole, "the good bytes did not load: {}", last_error());
                    assert!(!last_error().is_empty(), "a failed load leaves a message");
                } else if whole {
                    handles.push(h);
                } else {
                    // A changed byte may still make a loadable policy (a weight's bit: its
                    // actions may then be anything, even refused as NaN), so it is queried
                    // and freed, not acted with.
                    // SAFETY: h is live, used by this thread only, and freed once here.
                    unsafe {
                        let _ = (d3rq_policy_obs_len(h), d3rq_policy_action_dim(h));
                        let _ = CStr::from_ptr(d3rq_policy_describe(h));
                        d3rq_policy_free(h);
                    }
                }
            }
            4 if !handles.is_empty() => {
                let h = handles.swap_remove(a as usize % handles.len());
                // SAFETY: h is live and removed from the list, so it is never used again.
                unsafe { d3rq_policy_free(h) };
            }
            _ => {
                // SAFETY: NULL is documented as ignored.
                unsafe { d3rq_policy_free(std::ptr::null_mut()) };
            }
        }
    }
    for h in handles {
        // SAFETY: every handle left is live and freed once.
        unsafe { d3rq_policy_free(h) };
    }
    // Refused calls are part of most sequences and checked above: the sequence as a whole
    // passes when every call kept its contract.
    Outcome::Accepted
}

#[test]
fn c_abi_call_sequences_never_crash() {
    let dir = scratch("fuzz-c-abi");
    let files = files(&dir);
    // Seeds: load and act right; query a NULL handle; load then free twice over; load from
    // bytes (whole, then cut, then changed) and act.
    let corpus = vec![
        vec![0, 0, 1, 1, 1, 2, 3, 1, 0, 4, 0, 0],
        vec![3, 0, 0, 5, 0, 0],
        vec![0, 0, 0, 0, 0, 1, 1, 2, 7, 4, 1, 0, 4, 0, 0],
        vec![6, 0, 0, 1, 1, 2, 6, 1, 128, 6, 2, 77, 3, 1, 0],
    ];
    let report = Campaign::new("c-abi", 20)
        .allocator(&ALLOC)
        .run(&corpus, None, |b| run_calls(&files, b));
    let _ = std::fs::remove_dir_all(&dir);
    report.assert_clean();
}
