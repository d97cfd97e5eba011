//! What the crate's two binaries share: `trainer` (train, export, compare, config) and
//! `trainer-lab` (the research commands: update benchmarks and profiles, the precision check,
//! DrQ-v2 parity bundles, acting and broker benchmarks). Bounded numeric flags, the stop
//! signals, and the process settings both start with.

pub mod bounded;
pub mod stop_signals;

/// libgomp (libtorch's OpenMP) spins its idle threads by default; on a machine shared with
/// other work, or between the learner's big kernels and single-observation acting, the spinning
/// thread steals the core the environment, renderer and sampler need (measured here: a state run
/// with GIFs 66 s spinning, 21 s passive; the pixel update itself also got faster). The policy is
/// read when libgomp loads, before `main`, so the process re-executes itself once with it set.
/// An explicit OMP_WAIT_POLICY in the environment is respected.
fn ensure_passive_openmp() {
    use std::os::unix::process::CommandExt;
    if std::env::var_os("OMP_WAIT_POLICY").is_some() {
        return;
    }
    if let Ok(exe) = std::env::current_exe() {
        let error = std::process::Command::new(exe)
            .args(std::env::args_os().skip(1))
            .env("OMP_WAIT_POLICY", "PASSIVE")
            .exec();
        // exec returns only on failure; carry on with libgomp's default then.
        eprintln!("note: could not re-execute with OMP_WAIT_POLICY=PASSIVE ({error})");
    }
}

/// The process settings a binary that runs libtorch starts with, first thing in `main`:
/// passive OpenMP threads (re-executing once to set them) and the allocator that keeps freed
/// memory ([`crate::memory`]).
pub fn start_process() {
    ensure_passive_openmp();
    if !crate::memory::keep_freed_memory()
        && std::env::var_os(crate::memory::KEEP_FREED_MEMORY_VAR).is_none()
    {
        eprintln!(
            "note: glibc refused the allocator settings; updates may run slower (page faults)"
        );
    }
}

/// `--gl`, the flag both binaries take.
#[derive(Debug, clap::Args)]
pub struct GlFlag {
    /// GL backend for rendering: auto (a GPU's EGL device, else OSMesa), egl or osmesa.
    /// Sets D3RQ_GL, which actor and env worker processes inherit.
    #[arg(long, global = true, value_name = "auto|egl|osmesa")]
    pub gl: Option<mujoco::GlChoice>,
}

impl GlFlag {
    /// Sets the GL backend it names for this process and its children; before any thread
    /// exists, as it is read when the first renderer is made.
    pub fn apply(&self) {
        if let Some(gl) = self.gl {
            std::env::set_var(mujoco::gl::GL_ENV, gl.name());
        }
    }
}
