//! Compute kernels: convolution, dense, element-wise, layer normalisation, pooling.
//!
//! Convolution and dense layers — nearly all of a policy's work — have three paths: AVX-512F,
//! AVX2 + FMA (laptops, older servers) and portable Rust (any CPU, e.g. ARM boards). The
//! best one this CPU has is chosen once ([`isa`]); `D3RQ_RUNTIME_ISA=avx512|avx2|portable`
//! forces one (for benchmarks and tests; a path the CPU lacks is refused at load, see
//! [`selected_isa`]). Every path is tested against plain reference loops.

pub mod conv;
pub mod dense;
pub mod elementwise;
pub mod pool;

pub use elementwise::Activation;
use std::sync::OnceLock;

/// The instruction set a kernel runs with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Isa {
    /// x86-64 AVX-512F: 16-float vectors, 32 registers.
    Avx512,
    /// x86-64 AVX2 and FMA: 8-float vectors, 16 registers.
    Avx2,
    /// Plain Rust loops (what the compiler vectorises by itself).
    Portable,
}

impl Isa {
    /// The name `D3RQ_RUNTIME_ISA` takes.
    pub fn name(self) -> &'static str {
        match self {
            Isa::Avx512 => "avx512",
            Isa::Avx2 => "avx2",
            Isa::Portable => "portable",
        }
    }

    /// Whether this CPU can run the path.
    pub fn available(self) -> bool {
        match self {
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => is_x86_feature_detected!("avx512f"),
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma"),
            #[cfg(not(target_arch = "x86_64"))]
            Isa::Avx512 | Isa::Avx2 => false,
            Isa::Portable => true,
        }
    }

    /// The fastest path this CPU has.
    pub fn best() -> Isa {
        [Isa::Avx512, Isa::Avx2]
            .into_iter()
            .find(|i| i.available())
            .unwrap_or(Isa::Portable)
    }

    /// Every path this CPU can run, fastest first.
    pub fn all_available() -> Vec<Isa> {
        [Isa::Avx512, Isa::Avx2, Isa::Portable]
            .into_iter()
            .filter(|i| i.available())
            .collect()
    }
}

/// The path chosen for this process: `D3RQ_RUNTIME_ISA` if set (and the CPU has it), else
/// the best available (`D3RQ_RUNTIME_PORTABLE`, the older switch, still means portable).
/// An unknown value or a path this CPU lacks is an error naming both.
pub fn selected_isa() -> Result<Isa, String> {
    static SELECTED: OnceLock<Result<Isa, String>> = OnceLock::new();
    SELECTED
        .get_or_init(|| {
            let requested = std::env::var("D3RQ_RUNTIME_ISA").ok();
            let legacy_portable = std::env::var_os("D3RQ_RUNTIME_PORTABLE").is_some();
            choose(requested.as_deref(), legacy_portable)
        })
        .clone()
}

fn choose(requested: Option<&str>, legacy_portable: bool) -> Result<Isa, String> {
    let isa = match requested.map(str::trim) {
        None | Some("") if legacy_portable => Isa::Portable,
        None | Some("") | Some("auto") => return Ok(Isa::best()),
        Some("avx512") => Isa::Avx512,
        Some("avx2") => Isa::Avx2,
        Some("portable") => Isa::Portable,
        Some(other) => {
            return Err(format!(
                "D3RQ_RUNTIME_ISA={other} is not a kernel path (auto, avx512, avx2, portable)"
            ))
        }
    };
    if !isa.available() {
        return Err(format!(
            "D3RQ_RUNTIME_ISA={} but this CPU cannot run it (it has: {})",
            isa.name(),
            Isa::all_available()
                .iter()
                .map(|i| i.name())
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
    Ok(isa)
}

/// The path the kernels run with (the best available when the setting is invalid, which
/// `Policy::load` refuses before any kernel runs).
pub fn isa() -> Isa {
    selected_isa().unwrap_or_else(|_| Isa::best())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_isa_setting_is_parsed_and_checked_against_the_cpu() {
        assert_eq!(choose(None, false), Ok(Isa::best()));
        assert_eq!(choose(Some("auto"), false), Ok(Isa::best()));
        assert_eq!(choose(None, true), Ok(Isa::Portable));
        assert_eq!(choose(Some("portable"), false), Ok(Isa::Portable));
        assert!(choose(Some("sse9"), false).unwrap_err().contains("sse9"));
        for isa in [Isa::Avx512, Isa::Avx2] {
            match choose(Some(isa.name()), false) {
                Ok(got) => assert!(got == isa && isa.available()),
                Err(e) => assert!(!isa.available() && e.contains("cannot run"), "{e}"),
            }
        }
    }
}
