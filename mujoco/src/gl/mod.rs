//! The GL backend of the process: OSMesa (Mesa's software GL) or EGL (headless, on a GPU
//! driver's device or Mesa's surfaceless platform), loaded at run time.
//!
//! Why at run time: a GPU machine often has its driver's `libEGL` and no OSMesa, a desktop
//! the reverse; a binary linked against either would not start on the other. Neither library
//! is linked; the chosen one is opened on first use and a missing one is named in the error.
//!
//! Why one backend per process: MuJoCo 2.2 resolves its GL function pointers process-wide (in
//! `mjr_makeContext`, from whichever GL library's `GetProcAddress` it finds in the global
//! scope), so renderers of two backends in one process would call each other's functions.
//! The first renderer (or [`init`]) fixes the backend; asking for another afterwards is
//! refused. Worker processes choose their own.

mod egl;
mod osmesa;

use std::fmt;
use std::str::FromStr;
use std::sync::{Mutex, OnceLock};

use crate::error::{Error, Result};

/// The environment variable read when no backend was chosen in code: `auto`, `egl` or `osmesa`.
pub const GL_ENV: &str = "D3RQ_GL";

/// Which GL backend to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum GlChoice {
    /// EGL on a GPU driver's device if one is present, else OSMesa, else EGL on Mesa's
    /// surfaceless platform (the same software rasteriser as OSMesa).
    #[default]
    Auto,
    /// EGL: a GPU driver's device if present (`D3RQ_EGL_DEVICE=N` picks one), else Mesa's
    /// surfaceless platform.
    Egl,
    /// OSMesa.
    OsMesa,
}

impl GlChoice {
    /// The choice in `D3RQ_GL`, [`GlChoice::Auto`] when unset or empty.
    pub fn from_env() -> Result<GlChoice> {
        match std::env::var(GL_ENV) {
            Ok(v) if !v.trim().is_empty() => v
                .parse()
                .map_err(|e: String| Error::Render(format!("{GL_ENV}: {e}"))),
            _ => Ok(GlChoice::Auto),
        }
    }

    /// The name `FromStr` reads back (`auto`, `egl`, `osmesa`).
    pub fn name(self) -> &'static str {
        match self {
            GlChoice::Auto => "auto",
            GlChoice::Egl => "egl",
            GlChoice::OsMesa => "osmesa",
        }
    }
}

impl FromStr for GlChoice {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<GlChoice, String> {
        match s.trim().to_ascii_lowercase().as_str() {
            "auto" => Ok(GlChoice::Auto),
            "egl" => Ok(GlChoice::Egl),
            "osmesa" => Ok(GlChoice::OsMesa),
            other => Err(format!(
                "unknown GL backend '{other}': use auto, egl or osmesa"
            )),
        }
    }
}

impl fmt::Display for GlChoice {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The backend this process renders with.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum GlBackend {
    /// OSMesa.
    OsMesa,
    /// EGL on a GPU driver's device.
    EglDevice {
        /// The device's index in `eglQueryDevicesEXT`'s list.
        index: usize,
        /// Its DRM node (e.g. `/dev/dri/renderD128`) where the driver names one.
        node: Option<String>,
    },
    /// EGL on Mesa's surfaceless platform (software rasterisation, llvmpipe).
    EglSurfaceless,
}

impl GlBackend {
    /// The choice that selects exactly this kind of backend (`egl` or `osmesa`), e.g. to pass
    /// to a worker process in [`GL_ENV`].
    pub fn choice(&self) -> GlChoice {
        match self {
            GlBackend::OsMesa => GlChoice::OsMesa,
            GlBackend::EglDevice { .. } | GlBackend::EglSurfaceless => GlChoice::Egl,
        }
    }
}

impl fmt::Display for GlBackend {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            GlBackend::OsMesa => f.write_str("OSMesa"),
            GlBackend::EglDevice { index, node } => match node {
                Some(node) => write!(f, "EGL device {index} ({node})"),
                None => write!(f, "EGL device {index}"),
            },
            GlBackend::EglSurfaceless => f.write_str("EGL surfaceless (Mesa)"),
        }
    }
}

/// The loaded backend, kept for the life of the process: MuJoCo holds function pointers into it.
enum Loaded {
    OsMesa(osmesa::OsMesa),
    Egl(egl::Egl),
}

impl Loaded {
    fn backend(&self) -> GlBackend {
        match self {
            Loaded::OsMesa(_) => GlBackend::OsMesa,
            Loaded::Egl(egl) => egl.backend(),
        }
    }
}

static LOADED: OnceLock<Loaded> = OnceLock::new();
/// Serialises the first load, so two threads do not open two backends.
static LOADING: Mutex<()> = Mutex::new(());

/// Loads the backend `choice` asks for, once per process, and returns it. A later call whose
/// choice the loaded backend does not satisfy (`egl` after OSMesa was loaded, or the reverse)
/// is refused; `auto` accepts whatever is loaded.
pub fn init(choice: GlChoice) -> Result<GlBackend> {
    Ok(load(choice)?.backend())
}

/// The process's backend, loading the one `D3RQ_GL` asks for on first use.
pub fn backend() -> Result<GlBackend> {
    Ok(loaded()?.backend())
}

/// The backend if one is loaded, without loading any.
pub fn loaded_backend() -> Option<GlBackend> {
    LOADED.get().map(Loaded::backend)
}

fn loaded() -> Result<&'static Loaded> {
    match LOADED.get() {
        Some(l) => Ok(l),
        None => load(GlChoice::from_env()?),
    }
}

fn load(choice: GlChoice) -> Result<&'static Loaded> {
    // A poisoned lock only means another thread panicked while loading; nothing was stored.
    let _guard = LOADING.lock().unwrap_or_else(|e| e.into_inner());
    if let Some(l) = LOADED.get() {
        let have = l.backend();
        if choice != GlChoice::Auto && have.choice() != choice {
            return Err(Error::Render(format!(
                "this process already renders with {have}; MuJoCo 2.2 loads GL functions \
                 process-wide, so one process uses one backend (render with {choice} in \
                 another process, e.g. {GL_ENV}={choice})"
            )));
        }
        return Ok(l);
    }
    let loaded = match choice {
        GlChoice::OsMesa => Loaded::OsMesa(osmesa::OsMesa::load()?),
        GlChoice::Egl => Loaded::Egl(egl::Egl::load(egl::Platform::DeviceElseSurfaceless)?),
        GlChoice::Auto => load_auto()?,
    };
    Ok(LOADED.get_or_init(|| loaded))
}

/// EGL on a GPU device, else OSMesa, else EGL surfaceless; the error names all three tries.
fn load_auto() -> Result<Loaded> {
    let device = match egl::Egl::load(egl::Platform::DeviceOnly) {
        Ok(egl) => return Ok(Loaded::Egl(egl)),
        Err(e) => e,
    };
    let osmesa = match osmesa::OsMesa::load() {
        Ok(o) => return Ok(Loaded::OsMesa(o)),
        Err(e) => e,
    };
    match egl::Egl::load(egl::Platform::SurfacelessOnly) {
        Ok(egl) => Ok(Loaded::Egl(egl)),
        Err(surfaceless) => Err(Error::Render(format!(
            "no GL backend could be loaded ({GL_ENV}=auto tried three): EGL device: {}; \
             OSMesa: {}; EGL surfaceless: {}",
            strip(device),
            strip(osmesa),
            strip(surfaceless)
        ))),
    }
}

/// The message of a render error without its "rendering: " prefix, to nest it.
fn strip(e: Error) -> String {
    match e {
        Error::Render(m) => m,
        other => other.to_string(),
    }
}

/// One GL context of the loaded backend, current on the thread that last used it.
pub(crate) enum Context {
    OsMesa(osmesa::Context),
    Egl(egl::Context),
}

impl Context {
    /// A new context; OSMesa also needs a default framebuffer of `window` pixels (frames are
    /// drawn into MuJoCo's own offscreen buffer, never into it).
    pub(crate) fn new(window: (i32, i32)) -> Result<Context> {
        Ok(match loaded()? {
            Loaded::OsMesa(lib) => Context::OsMesa(lib.context(window)?),
            Loaded::Egl(lib) => Context::Egl(lib.context()?),
        })
    }

    /// Makes this context current on the calling thread (cheap when it already is).
    pub(crate) fn make_current(&mut self) -> Result<()> {
        match self {
            Context::OsMesa(c) => c.make_current(),
            Context::Egl(c) => c.make_current(),
        }
    }

    /// Releases the calling thread's current context (before the context is destroyed).
    pub(crate) fn release(&mut self) {
        match self {
            Context::OsMesa(c) => c.release(),
            Context::Egl(c) => c.release(),
        }
    }

    /// `glGetString(GL_RENDERER)` of this context (e.g. "llvmpipe (LLVM 15.0.6, 256 bits)").
    pub(crate) fn renderer_name(&mut self) -> Result<String> {
        self.make_current()?;
        let get = match self {
            Context::OsMesa(c) => c.proc_address(c"glGetString"),
            Context::Egl(c) => c.proc_address(c"glGetString"),
        };
        let Some(get) = get else {
            return Err(Error::Render("the GL library has no glGetString".into()));
        };
        /// `GL_RENDERER`.
        const GL_RENDERER: u32 = 0x1F01;
        // SAFETY: `get` is glGetString of the backend whose context is current on this
        // thread; it returns NULL or a NUL-terminated static string.
        let name = unsafe {
            let get: unsafe extern "C" fn(u32) -> *const std::ffi::c_char =
                std::mem::transmute(get);
            let p = get(GL_RENDERER);
            if p.is_null() {
                return Err(Error::Render(
                    "glGetString(GL_RENDERER) returned NULL".into(),
                ));
            }
            std::ffi::CStr::from_ptr(p).to_string_lossy().into_owned()
        };
        Ok(name)
    }
}

/// Opens a shared library by name with its symbols in the global scope, where MuJoCo's GL
/// loader looks for `eglGetProcAddress` / `OSMesaGetProcAddress` first.
fn open_global(name: &str) -> std::result::Result<libloading::Library, libloading::Error> {
    use libloading::os::unix::{Library, RTLD_GLOBAL, RTLD_NOW};
    // SAFETY: these GL libraries run no initialisers with preconditions on the caller.
    unsafe { Library::open(Some(name), RTLD_NOW | RTLD_GLOBAL) }.map(Into::into)
}

/// Opens a shared library by name, its symbols private (for probing without committing).
fn open_local(name: &str) -> std::result::Result<libloading::Library, libloading::Error> {
    use libloading::os::unix::{Library, RTLD_LOCAL, RTLD_NOW};
    // SAFETY: as in open_global.
    unsafe { Library::open(Some(name), RTLD_NOW | RTLD_LOCAL) }.map(Into::into)
}

/// Opens the first library that loads: the one the variable `env` names, else each of
/// `defaults` in turn. On failure, the names tried and the loader's errors (each joined), for
/// the backend's message.
fn open_first(
    env: &str,
    defaults: &[&str],
    open: fn(&str) -> std::result::Result<libloading::Library, libloading::Error>,
) -> std::result::Result<(String, libloading::Library), (String, String)> {
    let names: Vec<String> = match std::env::var(env) {
        Ok(v) if !v.is_empty() => vec![v],
        _ => defaults.iter().map(|s| s.to_string()).collect(),
    };
    let mut errors = Vec::new();
    for name in &names {
        match open(name) {
            Ok(l) => return Ok((name.clone(), l)),
            Err(e) => errors.push(e.to_string()),
        }
    }
    Err((names.join(", "), errors.join("; ")))
}

/// The function `name` of `lib` (`lib_name` for the error).
///
/// # Safety
/// `T` must be the function's C signature.
unsafe fn function<T: Copy>(lib: &libloading::Library, lib_name: &str, name: &str) -> Result<T> {
    // SAFETY: the caller gives the signature.
    let f: libloading::Symbol<'_, T> = unsafe { lib.get(name.as_bytes()) }
        .map_err(|e| Error::Render(format!("{lib_name} has no {name}: {e}")))?;
    Ok(*f)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn choices_parse_and_print_back() {
        for c in [GlChoice::Auto, GlChoice::Egl, GlChoice::OsMesa] {
            assert_eq!(c.name().parse::<GlChoice>(), Ok(c));
        }
        assert_eq!(" EGL ".parse::<GlChoice>(), Ok(GlChoice::Egl));
        let err = "vulkan".parse::<GlChoice>().unwrap_err();
        assert!(err.contains("vulkan") && err.contains("osmesa"), "{err}");
    }

    #[test]
    fn backends_name_their_choice() {
        assert_eq!(GlBackend::OsMesa.choice(), GlChoice::OsMesa);
        assert_eq!(GlBackend::EglSurfaceless.choice(), GlChoice::Egl);
        let dev = GlBackend::EglDevice {
            index: 1,
            node: Some("/dev/dri/renderD129".into()),
        };
        assert_eq!(dev.choice(), GlChoice::Egl);
        assert_eq!(dev.to_string(), "EGL device 1 (/dev/dri/renderD129)");
    }
}
