//! Picking the compute device and thread count, the precision and the conv kernels for it:
//! what this machine can run (CPU probing) and what it runs best.
//!
//! torch-sys links `libtorch_cuda.so` only when the linker sees a symbol used from it, and the
//! trainer uses none directly, so the CUDA backend is loaded here at run time with `dlopen`
//! (its static initialisers register the CUDA hooks). On a CPU-only machine that load fails
//! harmlessly (PyPI's wheel needs cuDNN, cuBLAS, ... which only a CUDA install has), so one
//! binary serves both.

use std::ffi::{CStr, CString};

use serde::{Deserialize, Serialize};
use tch::Device;

/// Where tensors live.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DeviceChoice {
    /// The CPU.
    Cpu,
    /// The first CUDA GPU (an error if libtorch has none).
    Cuda,
    /// CUDA if available, else the CPU.
    Auto,
}

/// Numeric precision of a part of the networks' compute.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    /// bf16 where the device computes it natively (a CPU with AVX512-BF16 or AMX), else f32;
    /// f32 on CUDA (bf16 learning was measured on the CPU only). Resolved when a run starts.
    Auto,
    /// Everything in f32.
    F32,
    /// bfloat16 compute with f32 master weights (autocast-style): inputs and weights are cast
    /// for the matmul / convolution, normalisation, softmax and losses stay f32.
    Bf16,
}

impl Precision {
    /// The tensor kind of the compute (`Auto` unresolved computes in f32).
    pub fn kind(self) -> tch::Kind {
        match self {
            Precision::Bf16 => tch::Kind::BFloat16,
            Precision::F32 | Precision::Auto => tch::Kind::Float,
        }
    }

    /// `Auto` made concrete for `device`; explicit choices are kept.
    pub fn resolve(self, device: tch::Device) -> Precision {
        match (self, device) {
            (Precision::Auto, tch::Device::Cpu) if cpu_has_native_bf16() => Precision::Bf16,
            (Precision::Auto, _) => Precision::F32,
            (p, _) => p,
        }
    }
}

/// Which kernels run the conv encoder where it runs on the CPU: the learner on a CPU device,
/// and the actors' and evaluations' policies on any (a CUDA learner uses cuDNN whatever this
/// says).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ConvKernels {
    /// `native` where it was measured faster (f32 on an AVX2 + FMA CPU without AVX-512: the
    /// whole update 1.08–1.15× faster there; bf16 on a CPU with AVX512-BF16), else
    /// `libtorch`. Resolved on the machine that runs, so a run resumed elsewhere picks again.
    #[default]
    Auto,
    /// libtorch's convolutions (oneDNN on the CPU), through autograd.
    Libtorch,
    /// This crate's kernels (`nets::native_conv`): in f32 (AVX2 + FMA) all of the update's
    /// convolutions; in bf16 (AVX512-BF16) the weight gradients, with libtorch's forwards and
    /// input gradients.
    Native,
}

impl ConvKernels {
    /// `Auto` made concrete for this CPU and the (resolved) encoder `precision`; an explicit
    /// `native` where it cannot run is an error naming why.
    pub fn resolve(self, precision: Precision) -> Result<ConvKernels, KernelChoiceError> {
        let bf16 = precision == Precision::Bf16;
        match self {
            ConvKernels::Auto if !bf16 && cpu_has_avx2_fma() && !cpu_has_avx512f() => {
                Ok(ConvKernels::Native)
            }
            ConvKernels::Auto if bf16 && cpu_has_avx512_bf16() => Ok(ConvKernels::Native),
            ConvKernels::Auto => Ok(ConvKernels::Libtorch),
            ConvKernels::Native if bf16 && !cpu_has_avx512_bf16() => {
                Err(KernelChoiceError::NoAvx512Bf16)
            }
            ConvKernels::Native if !bf16 && !cpu_has_avx2_fma() => {
                Err(KernelChoiceError::NoAvx2Fma)
            }
            k => Ok(k),
        }
    }
}

/// Why `conv_kernels` cannot be what was asked for on this machine.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum KernelChoiceError {
    /// The bf16 kernels need AVX-512F and AVX512-BF16.
    #[error(
        "conv_kernels = \"native\" with a bf16 encoder needs AVX-512F and AVX512-BF16, which \
         this CPU lacks: set precision = \"f32\", or conv_kernels = \"libtorch\" (or auto)"
    )]
    NoAvx512Bf16,
    /// This CPU cannot run them.
    #[error(
        "this CPU lacks AVX2 and FMA, which the native convolutions need; set conv_kernels = \
         \"auto\" or \"libtorch\" (on a resumed run: --set conv_kernels=auto)"
    )]
    NoAvx2Fma,
}

/// Whether this CPU has AVX2 and FMA (what the native convolutions need).
pub fn cpu_has_avx2_fma() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Whether this CPU has AVX-512F (where the native kernels have not been measured against
/// oneDNN's AVX-512 ones).
fn cpu_has_avx512f() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx512f")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Whether this CPU has AVX-512F and AVX512-BF16 (what the native bf16 weight gradients
/// need).
pub fn cpu_has_avx512_bf16() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx512f")
            && std::arch::is_x86_feature_detected!("avx512bf16")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Whether this CPU computes bf16 natively (AVX512-BF16 or AMX-BF16): without it, libtorch
/// emulates bf16 and it is slower than f32.
pub fn cpu_has_native_bf16() -> bool {
    std::fs::read_to_string("/proc/cpuinfo")
        .map(|info| {
            info.lines()
                .filter(|l| l.starts_with("flags"))
                .take(1)
                .any(|l| {
                    l.split_whitespace()
                        .any(|f| f == "avx512_bf16" || f == "amx_bf16")
                })
        })
        .unwrap_or(false)
}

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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn conv_kernels_resolve_per_cpu_and_refuse_native_where_it_cannot_run() {
        let native_here = cpu_has_avx2_fma() && !cpu_has_avx512f();
        let auto = ConvKernels::Auto.resolve(Precision::F32).unwrap();
        assert_eq!(auto == ConvKernels::Native, native_here);
        // bf16 is native where AVX512-BF16 runs it; elsewhere an explicit native says what
        // to change.
        let bf16_here = cpu_has_avx512_bf16();
        let auto = ConvKernels::Auto.resolve(Precision::Bf16).unwrap();
        assert_eq!(auto == ConvKernels::Native, bf16_here);
        match ConvKernels::Native.resolve(Precision::Bf16) {
            Ok(k) => assert!(bf16_here && k == ConvKernels::Native),
            Err(e) => {
                let message = e.to_string();
                assert!(
                    !bf16_here && message.contains("precision") && message.contains("libtorch"),
                    "{message}"
                );
            }
        }
        assert_eq!(
            ConvKernels::Libtorch.resolve(Precision::F32),
            Ok(ConvKernels::Libtorch)
        );
    }
}
