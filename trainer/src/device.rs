//! Picking the compute device and thread count.
//!
//! torch-sys links `libtorch_cuda.so` only when the linker sees a symbol used from it, and the
//! trainer uses none directly, so the CUDA backend is loaded here at run time with `dlopen`
//! (its static initialisers register the CUDA hooks). On a CPU-only machine that load fails
//! harmlessly (PyPI's wheel needs cuDNN, cuBLAS, ... which only a CUDA install has), so one
//! binary serves both.

use std::ffi::{CStr, CString};

use tch::Device;

use crate::config::DeviceChoice;

/// libtorch's lib directory, baked in by build.rs (also the binary's rpath).
pub const LIBTORCH_LIB: &str = env!("D3RQ_LIBTORCH_LIB");

/// Why the requested device cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum DeviceError {
    /// `--device cuda` without a usable CUDA libtorch.
    #[error(
        "--device cuda: CUDA is not available ({0}). Use --device cpu or auto, or run where the \
         CUDA libraries that libtorch_cuda.so needs are installed (point LD_LIBRARY_PATH at \
         that torch's lib/, found with `python3 -c 'import torch; print(torch.__file__)'`)"
    )]
    NoCuda(String),
}

/// Tries to load libtorch's CUDA backend; returns the loader's message on failure.
fn load_cuda_backend() -> Result<(), String> {
    let mut errors = Vec::new();
    // The bare name first (LD_LIBRARY_PATH, then the binary's runpath), then the build's path.
    for candidate in [
        "libtorch_cuda.so".to_string(),
        format!("{LIBTORCH_LIB}/libtorch_cuda.so"),
    ] {
        let Ok(name) = CString::new(candidate.clone()) else {
            continue;
        };
        // SAFETY: `name` is a valid NUL-terminated string; dlopen has no other preconditions.
        // The handle is deliberately never closed: the library must stay loaded for the
        // process's lifetime once its hooks are registered.
        let handle = unsafe { libc::dlopen(name.as_ptr(), libc::RTLD_NOW | libc::RTLD_GLOBAL) };
        if !handle.is_null() {
            return Ok(());
        }
        // SAFETY: dlerror returns either NULL or a pointer to a NUL-terminated string owned by
        // the loader, valid until the next dl* call on this thread; it is copied at once.
        let message = unsafe {
            let e = libc::dlerror();
            if e.is_null() {
                "unknown dlopen error".to_string()
            } else {
                CStr::from_ptr(e).to_string_lossy().into_owned()
            }
        };
        errors.push(message);
    }
    Err(errors.join("; "))
}

/// The device for `choice`: `auto` takes CUDA when it loads and sees a GPU.
pub fn select_device(choice: DeviceChoice) -> Result<Device, DeviceError> {
    if choice == DeviceChoice::Cpu {
        return Ok(Device::Cpu);
    }
    let cuda = load_cuda_backend().and_then(|()| {
        if tch::Cuda::is_available() {
            Ok(())
        } else {
            Err("libtorch_cuda loaded but no GPU is visible".to_string())
        }
    });
    match (choice, cuda) {
        (_, Ok(())) => Ok(Device::Cuda(0)),
        (DeviceChoice::Cuda, Err(e)) => Err(DeviceError::NoCuda(e)),
        (_, Err(_)) => Ok(Device::Cpu),
    }
}

/// Sets libtorch's intra-op thread count (`0` keeps its default, one per core).
pub fn set_threads(threads: usize) {
    if threads > 0 {
        tch::set_num_threads(threads as i32);
    }
}

/// A short description, e.g. `cpu (2 threads)` or `cuda:0`.
pub fn describe(device: Device) -> String {
    match device {
        Device::Cpu => format!("cpu ({} threads)", tch::get_num_threads()),
        Device::Cuda(i) => format!("cuda:{i}"),
        other => format!("{other:?}"),
    }
}
