//! Compute kernels: convolution, dense, element-wise, layer normalisation, pooling.
//!
//! Convolution and dense layers have a portable path and, on x86-64 with AVX-512F (detected once at run
//! time), a vectorised one; both are tested against plain reference loops.

pub mod conv;
pub mod dense;
pub mod elementwise;
pub mod pool;

pub use elementwise::Activation;

/// Whether the AVX-512 kernels may run here (cached CPU feature detection).
#[cfg(target_arch = "x86_64")]
pub fn has_avx512() -> bool {
    use std::sync::OnceLock;
    static HAS: OnceLock<bool> = OnceLock::new();
    *HAS.get_or_init(|| {
        std::env::var_os("D3RQ_RUNTIME_PORTABLE").is_none() && is_x86_feature_detected!("avx512f")
    })
}
