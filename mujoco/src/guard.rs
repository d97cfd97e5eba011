//! MuJoCo's error and warning handlers.
//!
//! By default MuJoCo prints a fatal error and calls `exit()`. The C guard in
//! `mujoco-sys/shim` replaces that handler: each call that may fail runs inside
//! `setjmp`, and the handler jumps back with the message, so an error becomes an
//! [`Error::Mujoco`] and the process lives on. Warnings (unstable simulation, NaN
//! values, full contact buffers) are collected per thread and can be read with
//! [`take_warning_messages`].

use std::cell::RefCell;
use std::ffi::{c_char, CStr};
use std::sync::Once;

use crate::error::{Error, Result};

/// Keep at most this many warning messages per thread; older ones are dropped.
const MAX_WARNINGS: usize = 256;

thread_local! {
    static WARNINGS: RefCell<Vec<String>> = const { RefCell::new(Vec::new()) };
}

extern "C" fn on_warning(msg: *const c_char) {
    if msg.is_null() {
        return;
    }
    // SAFETY: MuJoCo passes a NUL-terminated message that lives for this call.
    let text = unsafe { CStr::from_ptr(msg) }
        .to_string_lossy()
        .into_owned();
    // Never panic across the C boundary: a failed borrow just drops the message.
    let _ = WARNINGS.try_with(|w| {
        if let Ok(mut w) = w.try_borrow_mut() {
            if w.len() >= MAX_WARNINGS {
                w.remove(0);
            }
            w.push(text);
        }
    });
}

/// Installs the handlers once per process. Every entry point of this crate calls it.
pub(crate) fn install() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // SAFETY: sets two global function pointers in libmujoco before other threads can
        // use MuJoCo through this crate (the Once orders it before any guarded call).
        unsafe { mujoco_sys::mjguard_install_handlers(Some(on_warning)) }
    });
}

/// Takes the MuJoCo warning messages raised on this thread since the last call.
pub fn take_warning_messages() -> Vec<String> {
    WARNINGS.with(|w| std::mem::take(&mut *w.borrow_mut()))
}

/// Turns a guarded call's return code into a `Result`.
pub(crate) fn check(rc: i32, call: &'static str) -> Result<()> {
    if rc == 0 {
        return Ok(());
    }
    // SAFETY: mjguard_last_error returns a pointer to a NUL-terminated thread-local buffer.
    let message = unsafe { CStr::from_ptr(mujoco_sys::mjguard_last_error()) }
        .to_string_lossy()
        .into_owned();
    Err(Error::Mujoco { call, message })
}
