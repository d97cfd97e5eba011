//! The C library of d3rq's policy runtime (`libd3rq_runtime.so`): load a policy (from a file
//! or from bytes in memory), act, offer it new versions from another thread (taken between
//! two actions), free, read the last error. Declared in `runtime-c/include/d3rq_runtime.h` (generated from
//! this file by cbindgen; the `c_header_is_current` test fails when they drift apart). Rust
//! programs use the `runtime` crate directly.
//!
//! Every function catches panics (none should happen) so no Rust unwinding crosses into C.
//! Functions that fail return NULL or a negative code and leave a message for
//! [`d3rq_last_error`] on the calling thread.

use runtime::{LoadOptions, Policy, PolicyUpdater, WeightPrecision};
use std::cell::RefCell;
use std::ffi::{c_char, CStr, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};

/// A loaded policy. Opaque to C; one per thread that acts (acting is not thread-safe on one
/// handle, loading one handle per thread is).
pub struct D3rqPolicy {
    policy: Policy,
    /// The last line `d3rq_policy_describe` returned (kept so its pointer stays valid).
    description: CString,
}

/// Success.
pub const D3RQ_OK: i32 = 0;
/// Failure; see `d3rq_last_error()`.
pub const D3RQ_ERROR: i32 = -1;

thread_local! {
    static LAST_ERROR: RefCell<CString> = RefCell::new(CString::default());
}

fn set_error(msg: impl Into<String>) {
    let mut bytes = msg.into().into_bytes();
    bytes.retain(|&b| b != 0);
    let c = CString::new(bytes).unwrap_or_default();
    LAST_ERROR.with(|e| *e.borrow_mut() = c);
}

fn guard<T>(fail: T, f: impl FnOnce() -> Result<T, String>) -> T {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(v)) => v,
        Ok(Err(msg)) => {
            set_error(msg);
            fail
        }
        Err(_) => {
            set_error("internal error: the runtime panicked (please report it)");
            fail
        }
    }
}

/// # Safety
/// `p` is NULL or a NUL-terminated string.
unsafe fn opt_str<'a>(p: *const c_char, what: &str) -> Result<Option<&'a str>, String> {
    if p.is_null() {
        return Ok(None);
    }
    // SAFETY: the caller guarantees a NUL-terminated string.
    let s = unsafe { CStr::from_ptr(p) };
    s.to_str()
        .map(Some)
        .map_err(|_| format!("{what} is not valid UTF-8"))
}

/// A flag of `d3rq_policy_load_with`: store the dense layers' weights as bfloat16 (half the
/// bytes each call streams, f32 arithmetic; approximate, see the runtime README's "bf16
/// dense weights"). Refused for a graph the native engine does not run.
pub const D3RQ_LOAD_BF16_DENSE_WEIGHTS: u32 = 1;

/// Loads the ONNX policy at `path` (UTF-8). `task` may be NULL; when given, a policy whose
/// metadata names another task is refused. Returns NULL on failure.
///
/// # Safety
/// `path` is a NUL-terminated string; `task` is NULL or one.
#[no_mangle]
pub unsafe extern "C" fn d3rq_policy_load(
    path: *const c_char,
    task: *const c_char,
) -> *mut D3rqPolicy {
    // SAFETY: forwarded from this function's contract.
    unsafe { d3rq_policy_load_with(path, task, 0) }
}

/// `d3rq_policy_load` with options: `flags` is 0 or `D3RQ_LOAD_BF16_DENSE_WEIGHTS`; other
/// bits are refused. Returns NULL on failure.
///
/// # Safety
/// `path` is a NUL-terminated string; `task` is NULL or one.
#[no_mangle]
pub unsafe extern "C" fn d3rq_policy_load_with(
    path: *const c_char,
    task: *const c_char,
    flags: u32,
) -> *mut D3rqPolicy {
    guard(std::ptr::null_mut(), || {
        // SAFETY: forwarded from this function's contract.
        let path = unsafe { opt_str(path, "path") }?.ok_or("path is NULL")?;
        // SAFETY: as above.
        let task = unsafe { opt_str(task, "task") }?;
        let opts = load_options(task, flags)?;
        let policy = Policy::load_with(path, &opts).map_err(|e| e.to_string())?;
        Ok(handle(policy))
    })
}

/// Loads an ONNX policy from `len` bytes at `bytes` already in memory (a policy version a
/// learner published, say), `name` (UTF-8; NULL: "policy bytes") standing for its path in
/// errors. `task` and `flags` as for `d3rq_policy_load_with`. The bytes are not kept: free
/// or reuse them after the call. Returns NULL on failure.
///
/// # Safety
/// `bytes` points to `len` readable bytes (or is NULL, refused); `name` and `task` are NULL
/// or NUL-terminated strings.
#[no_mangle]
pub unsafe extern "C" fn d3rq_policy_load_bytes(
    bytes: *const u8,
    len: usize,
    name: *const c_char,
    task: *const c_char,
    flags: u32,
) -> *mut D3rqPolicy {
    guard(std::ptr::null_mut(), || {
        if bytes.is_null() {
            return Err("bytes is NULL".into());
        }
        // SAFETY: the caller guarantees `len` readable bytes at `bytes`, not NULL (checked).
        let bytes = unsafe { std::slice::from_raw_parts(bytes, len) };
        // SAFETY: forwarded from this function's contract.
        let name = unsafe { opt_str(name, "name") }?.unwrap_or("policy bytes");
        // SAFETY: as above.
        let task = unsafe { opt_str(task, "task") }?;
        let opts = load_options(task, flags)?;
        let policy = Policy::load_bytes(bytes, name, &opts).map_err(|e| e.to_string())?;
        Ok(handle(policy))
    })
}

/// The options of `flags` for `task`, unknown bits refused.
fn load_options(task: Option<&str>, flags: u32) -> Result<LoadOptions, String> {
    let unknown = flags & !D3RQ_LOAD_BF16_DENSE_WEIGHTS;
    if unknown != 0 {
        return Err(format!(
            "unknown load flags {unknown:#x} (known: D3RQ_LOAD_BF16_DENSE_WEIGHTS = 1)"
        ));
    }
    Ok(LoadOptions {
        task: task.map(str::to_string),
        dense_weights: if flags & D3RQ_LOAD_BF16_DENSE_WEIGHTS != 0 {
            WeightPrecision::Bf16
        } else {
            WeightPrecision::F32
        },
        ..LoadOptions::default()
    })
}

fn handle(policy: Policy) -> *mut D3rqPolicy {
    Box::into_raw(Box::new(D3rqPolicy {
        policy,
        description: CString::default(),
    }))
}

/// Elements in one observation (0 if `policy` is NULL).
///
/// # Safety
/// `policy` is NULL or a live handle from `d3rq_policy_load`.
#[no_mangle]
pub unsafe extern "C" fn d3rq_policy_obs_len(policy: *const D3rqPolicy) -> usize {
    // SAFETY: NULL or live, per the contract.
    unsafe { policy.as_ref() }.map_or(0, |p| p.policy.info().obs_len())
}

/// Action dimensions (0 if `policy` is NULL).
///
/// # Safety
/// `policy` is NULL or a live handle from `d3rq_policy_load`.
#[no_mangle]
pub unsafe extern "C" fn d3rq_policy_action_dim(policy: *const D3rqPolicy) -> usize {
    // SAFETY: NULL or live, per the contract.
    unsafe { policy.as_ref() }.map_or(0, |p| p.policy.info().action_dim)
}

/// Whether the policy takes uint8 observations (1) or float ones (0); -1 if NULL.
///
/// # Safety
/// `policy` is NULL or a live handle from `d3rq_policy_load`.
#[no_mangle]
pub unsafe extern "C" fn d3rq_policy_input_is_u8(policy: *const D3rqPolicy) -> i32 {
    // SAFETY: NULL or live, per the contract.
    match unsafe { policy.as_ref() } {
        Some(p) => i32::from(p.policy.info().input_type == runtime::ElemType::U8),
        None => -1,
    }
}

/// One line saying how `policy` runs, for the embedder's log: the engine, the native
/// engine's kernel path, how the dense weights are stored, the threads per observation and,
/// when tract runs it, why; e.g. `engine native, kernels avx2, dense weights f32, 1 thread(s)
/// per observation`. Returns "" for NULL. The string stays valid until the next
/// `d3rq_policy_describe` or `d3rq_policy_free` of this handle.
///
/// # Safety
/// `policy` is NULL or a live handle used by no other thread meanwhile.
#[no_mangle]
pub unsafe extern "C" fn d3rq_policy_describe(policy: *mut D3rqPolicy) -> *const c_char {
    guard(c"".as_ptr(), || {
        // SAFETY: NULL or live and not used by another thread, per the contract.
        let Some(p) = (unsafe { policy.as_mut() }) else {
            return Ok(c"".as_ptr());
        };
        let info = p.policy.info();
        let mut line = format!("engine {}", info.engine);
        if let Some(isa) = info.kernels {
            line += &format!(", kernels {}", isa.name());
        }
        line += &format!(
            ", dense weights {}, {} thread(s) per observation",
            info.dense_weights.name(),
            p.policy.intra_threads()
        );
        if let Some(why) = &info.native_unavailable {
            line += &format!(" (not the native engine: {why})");
        }
        line.retain(|c| c != '\0');
        p.description = CString::new(line).unwrap_or_default();
        Ok(p.description.as_ptr())
    })
}

/// # Safety
/// See the callers.
unsafe fn act_common(
    policy: *mut D3rqPolicy,
    obs: runtime::Obs<'_>,
    action: *mut f32,
    action_len: usize,
) -> Result<i32, String> {
    // SAFETY: NULL or live and not used by another thread, per the callers' contract.
    let p = unsafe { policy.as_mut() }.ok_or("policy is NULL")?;
    if action.is_null() {
        return Err("action is NULL: pass a buffer of d3rq_policy_action_dim floats".into());
    }
    let a = p.policy.act(obs).map_err(|e| e.to_string())?;
    if action_len < a.len() {
        return Err(format!(
            "action buffer holds {action_len} floats, the policy outputs {}",
            a.len()
        ));
    }
    // SAFETY: `action` points to at least `action_len >= a.len()` writable floats.
    unsafe { std::ptr::copy_nonoverlapping(a.as_ptr(), action, a.len()) };
    Ok(D3RQ_OK)
}

/// Computes the action for one uint8 observation of `obs_len` bytes (C order, no batch
/// dimension) into `action` (room for `action_len` floats). Returns 0, or -1 on error.
///
/// # Safety
/// `policy` is a live handle used by no other thread meanwhile; `obs` points to `obs_len`
/// readable bytes; `action` to `action_len` writable floats.
#[no_mangle]
pub unsafe extern "C" fn d3rq_policy_act_u8(
    policy: *mut D3rqPolicy,
    obs: *const u8,
    obs_len: usize,
    action: *mut f32,
    action_len: usize,
) -> i32 {
    guard(D3RQ_ERROR, || {
        if obs.is_null() {
            return Err("obs is NULL".into());
        }
        // SAFETY: `obs` points to `obs_len` readable bytes (contract).
        let obs = unsafe { std::slice::from_raw_parts(obs, obs_len) };
        // SAFETY: forwarded contract.
        unsafe { act_common(policy, runtime::Obs::U8(obs), action, action_len) }
    })
}

/// Computes the action for one float observation of `obs_len` floats into `action`.
/// Returns 0, or -1 on error.
///
/// # Safety
/// As `d3rq_policy_act_u8`, with `obs` pointing to `obs_len` readable floats.
#[no_mangle]
pub unsafe extern "C" fn d3rq_policy_act_f32(
    policy: *mut D3rqPolicy,
    obs: *const f32,
    obs_len: usize,
    action: *mut f32,
    action_len: usize,
) -> i32 {
    guard(D3RQ_ERROR, || {
        if obs.is_null() {
            return Err("obs is NULL".into());
        }
        // SAFETY: `obs` points to `obs_len` readable floats (contract).
        let obs = unsafe { std::slice::from_raw_parts(obs, obs_len) };
        // SAFETY: forwarded contract.
        unsafe { act_common(policy, runtime::Obs::F32(obs), action, action_len) }
    })
}

/// Computes each observation of `policy` on `threads` threads together (1: the calling thread
/// alone, the default): the latency mode for a control process with a core to spare, the same
/// actions bit for bit. The helpers spin for 1 ms after each observation, then park, and take
/// the calling thread's scheduling policy and priority (call this after the control thread's
/// real-time setup). Returns 0, or -1 on error (NULL handle, 0 threads, more threads than the
/// process's CPUs, a policy on the tract engine).
///
/// # Safety
/// `policy` is NULL or a live handle used by no other thread meanwhile.
#[no_mangle]
pub unsafe extern "C" fn d3rq_policy_set_intra_threads(
    policy: *mut D3rqPolicy,
    threads: usize,
) -> i32 {
    guard(D3RQ_ERROR, || {
        // SAFETY: NULL or live and not used by another thread, per the contract.
        let p = unsafe { policy.as_mut() }.ok_or("policy is NULL")?;
        p.policy
            .set_intra_threads(threads)
            .map_err(|e| e.to_string())?;
        Ok(D3RQ_OK)
    })
}

/// The version `policy` acts with: 0 as loaded, then each version it took from an updater
/// (0 if `policy` is NULL).
///
/// # Safety
/// `policy` is NULL or a live handle used by no other thread meanwhile.
#[no_mangle]
pub unsafe extern "C" fn d3rq_policy_version(policy: *const D3rqPolicy) -> u64 {
    // SAFETY: NULL or live, per the contract.
    unsafe { policy.as_ref() }.map_or(0, |p| p.policy.version())
}

/// Offers new versions to one running policy. Opaque to C. Unlike a policy handle, an
/// updater may be used from any thread, by several at once; free it with
/// `d3rq_updater_free` (before or after its policy).
pub struct D3rqUpdater {
    updater: PolicyUpdater,
    /// The running policy's task: versions of another task are refused at load.
    task: Option<String>,
}

/// An updater for `policy`: versions offered through it are loaded, checked against the
/// running policy's input, output, task, frame stack and action repeat, and run once on the
/// offering thread; the policy takes the newest at its next `d3rq_policy_act_*` call (no
/// allocation, lock or system call there). Returns NULL on failure.
///
/// # Safety
/// `policy` is a live handle used by no other thread meanwhile.
#[no_mangle]
pub unsafe extern "C" fn d3rq_policy_updater(policy: *mut D3rqPolicy) -> *mut D3rqUpdater {
    guard(std::ptr::null_mut(), || {
        // SAFETY: live and not used by another thread, per the contract.
        let p = unsafe { policy.as_mut() }.ok_or("policy is NULL")?;
        let task = p.policy.info().task.clone();
        let updater = p.policy.updater();
        Ok(Box::into_raw(Box::new(D3rqUpdater { updater, task })))
    })
}

/// Loads the ONNX policy at `path` (`flags` as for `d3rq_policy_load_with`) and offers it as
/// version `version`. Returns 0, or -1 when it cannot be loaded or is refused (another
/// contract, its policy freed): the running policy then goes on with the version it has, and
/// `d3rq_last_error()` says why.
///
/// # Safety
/// `updater` is a live handle from `d3rq_policy_updater`; `path` a NUL-terminated string.
#[no_mangle]
pub unsafe extern "C" fn d3rq_updater_offer_file(
    updater: *const D3rqUpdater,
    path: *const c_char,
    version: u64,
    flags: u32,
) -> i32 {
    guard(D3RQ_ERROR, || {
        // SAFETY: live, per the contract.
        let u = unsafe { updater.as_ref() }.ok_or("updater is NULL")?;
        // SAFETY: forwarded from this function's contract.
        let path = unsafe { opt_str(path, "path") }?.ok_or("path is NULL")?;
        let opts = load_options(u.task.as_deref(), flags)?;
        offer(u, Policy::load_with(path, &opts), version)
    })
}

/// `d3rq_updater_offer_file` for an ONNX policy of `len` bytes at `bytes` (a version a
/// learner published), `name` (NULL: "policy version N") standing for its path in errors.
/// The bytes are not kept.
///
/// # Safety
/// `updater` is a live handle from `d3rq_policy_updater`; `bytes` points to `len` readable
/// bytes; `name` is NULL or a NUL-terminated string.
#[no_mangle]
pub unsafe extern "C" fn d3rq_updater_offer_bytes(
    updater: *const D3rqUpdater,
    bytes: *const u8,
    len: usize,
    name: *const c_char,
    version: u64,
    flags: u32,
) -> i32 {
    guard(D3RQ_ERROR, || {
        // SAFETY: live, per the contract.
        let u = unsafe { updater.as_ref() }.ok_or("updater is NULL")?;
        if bytes.is_null() {
            return Err("bytes is NULL".into());
        }
        // SAFETY: the caller guarantees `len` readable bytes at `bytes`, not NULL (checked).
        let bytes = unsafe { std::slice::from_raw_parts(bytes, len) };
        // SAFETY: forwarded from this function's contract.
        let name = unsafe { opt_str(name, "name") }?
            .map_or_else(|| format!("policy version {version}"), str::to_string);
        let opts = load_options(u.task.as_deref(), flags)?;
        offer(u, Policy::load_bytes(bytes, &name, &opts), version)
    })
}

/// Offers `loaded` as `version` through `u`, or says why not.
fn offer(u: &D3rqUpdater, loaded: runtime::Result<Policy>, version: u64) -> Result<i32, String> {
    let policy = loaded.map_err(|e| {
        format!(
            "policy version {version} not loaded: {e}; the running policy keeps the version it has"
        )
    })?;
    u.updater
        .offer(policy, version)
        .map_err(|e| e.to_string())?;
    Ok(D3RQ_OK)
}

/// The version the updater's policy acts with (0 if `updater` is NULL).
///
/// # Safety
/// `updater` is NULL or a live handle from `d3rq_policy_updater`.
#[no_mangle]
pub unsafe extern "C" fn d3rq_updater_running_version(updater: *const D3rqUpdater) -> u64 {
    // SAFETY: NULL or live, per the contract.
    unsafe { updater.as_ref() }.map_or(0, |u| u.updater.running_version())
}

/// Frees, on the calling thread, the version the policy last replaced (each offer does this
/// first; a loader that offers rarely may call this after the policy took a version).
///
/// # Safety
/// `updater` is NULL or a live handle from `d3rq_policy_updater`.
#[no_mangle]
pub unsafe extern "C" fn d3rq_updater_collect(updater: *const D3rqUpdater) {
    // SAFETY: NULL or live, per the contract.
    if let Some(u) = unsafe { updater.as_ref() } {
        u.updater.collect();
    }
}

/// Frees an updater from `d3rq_policy_updater` (NULL is ignored). Its policy acts on.
///
/// # Safety
/// `updater` is NULL or a live handle, not used afterwards.
#[no_mangle]
pub unsafe extern "C" fn d3rq_updater_free(updater: *mut D3rqUpdater) {
    if !updater.is_null() {
        // SAFETY: the handle came from `Box::into_raw` in `d3rq_policy_updater`, freed once.
        drop(unsafe { Box::from_raw(updater) });
    }
}

/// Frees a policy from `d3rq_policy_load` (NULL is ignored).
///
/// # Safety
/// `policy` is NULL or a live handle, not used afterwards.
#[no_mangle]
pub unsafe extern "C" fn d3rq_policy_free(policy: *mut D3rqPolicy) {
    if !policy.is_null() {
        // SAFETY: the handle came from `Box::into_raw` in `d3rq_policy_load` and is freed once.
        drop(unsafe { Box::from_raw(policy) });
    }
}

/// The message of the last failure on this thread ("" if none). Valid until the next
/// failing call on this thread.
#[no_mangle]
pub extern "C" fn d3rq_last_error() -> *const c_char {
    LAST_ERROR.with(|e| e.borrow().as_ptr())
}
