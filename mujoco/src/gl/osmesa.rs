//! OSMesa, Mesa's off-screen software GL (`libOSMesa.so.8`, Debian's `libosmesa6`), opened at
//! run time.

use std::ffi::{c_char, c_void, CStr};

use super::{function, open_first, open_global};
use crate::error::{Error, Result};

/// Names tried in order: Debian 12's soname, the older one, the development symlink.
const LIBRARY_NAMES: [&str; 3] = ["libOSMesa.so.8", "libOSMesa.so.6", "libOSMesa.so"];
/// Overrides the names above with one path or name (an install outside the loader's path).
const LIBRARY_ENV: &str = "D3RQ_OSMESA_LIBRARY";

/// `OSMESA_RGBA` (= `GL_RGBA`).
const OSMESA_RGBA: u32 = 0x1908;
/// `GL_FLOAT`, the pixel type of the default framebuffer (as in dm_control's OSMesa backend).
const GL_FLOAT: u32 = 0x1406;
/// Depth and stencil bits of the context (dm_control's values).
const DEPTH_BITS: i32 = 24;
const STENCIL_BITS: i32 = 8;

type CreateContextExt = unsafe extern "C" fn(u32, i32, i32, i32, *mut c_void) -> *mut c_void;
type MakeCurrent = unsafe extern "C" fn(*mut c_void, *mut c_void, u32, i32, i32) -> u8;
type GetCurrentContext = unsafe extern "C" fn() -> *mut c_void;
type DestroyContext = unsafe extern "C" fn(*mut c_void);
type GetProcAddress = unsafe extern "C" fn(*const c_char) -> *const c_void;

/// The opened library and the five functions we call.
pub(super) struct OsMesa {
    create_context_ext: CreateContextExt,
    make_current: MakeCurrent,
    get_current_context: GetCurrentContext,
    destroy_context: DestroyContext,
    get_proc_address: GetProcAddress,
    /// Kept open for the life of the process (the pointers above point into it).
    _library: libloading::Library,
}

impl OsMesa {
    /// Opens libOSMesa, or names what is missing and how to install it.
    pub(super) fn load() -> Result<OsMesa> {
        let (name, library) =
            open_first(LIBRARY_ENV, &LIBRARY_NAMES, open_global).map_err(|(names, errors)| {
                Error::Render(format!(
                    "OSMesa is not installed: could not open {names} ({errors}). Install it \
                     with `sudo apt-get install libosmesa6`, point {LIBRARY_ENV} at the \
                     library, or render with EGL (D3RQ_GL=egl)"
                ))
            })?;
        // SAFETY: each type is the function's signature in GL/osmesa.h.
        unsafe {
            Ok(OsMesa {
                create_context_ext: function(&library, &name, "OSMesaCreateContextExt")?,
                make_current: function(&library, &name, "OSMesaMakeCurrent")?,
                get_current_context: function(&library, &name, "OSMesaGetCurrentContext")?,
                destroy_context: function(&library, &name, "OSMesaDestroyContext")?,
                get_proc_address: function(&library, &name, "OSMesaGetProcAddress")?,
                _library: library,
            })
        }
    }

    /// A new RGBA context with a default framebuffer of `window` pixels.
    pub(super) fn context(&'static self, window: (i32, i32)) -> Result<Context> {
        let len = window.0.max(1) as usize * window.1.max(1) as usize * 4;
        let mut buffer = Vec::new();
        buffer.try_reserve_exact(len).map_err(|_| {
            Error::Render(format!(
                "the GL framebuffer needs {} MB, which cannot be allocated; ask for a smaller size",
                (len as u128 * 4) >> 20
            ))
        })?;
        buffer.resize(len, 0.0f32);
        // SAFETY: creating a context has no preconditions; NULL means failure.
        let raw = unsafe {
            (self.create_context_ext)(
                OSMESA_RGBA,
                DEPTH_BITS,
                STENCIL_BITS,
                0,
                std::ptr::null_mut(),
            )
        };
        if raw.is_null() {
            return Err(Error::Render("OSMesaCreateContextExt failed".into()));
        }
        Ok(Context {
            lib: self,
            raw,
            window: buffer,
            size: (window.0.max(1), window.1.max(1)),
        })
    }
}

/// One OSMesa context and its default framebuffer.
pub(crate) struct Context {
    lib: &'static OsMesa,
    raw: *mut c_void,
    window: Vec<f32>,
    size: (i32, i32),
}

impl Context {
    pub(super) fn make_current(&mut self) -> Result<()> {
        // SAFETY: raw is a live context and window holds size.0*size.1*4 floats.
        let ok = unsafe {
            if (self.lib.get_current_context)() == self.raw {
                return Ok(());
            }
            (self.lib.make_current)(
                self.raw,
                self.window.as_mut_ptr() as *mut c_void,
                GL_FLOAT,
                self.size.0,
                self.size.1,
            )
        };
        if ok == 0 {
            return Err(Error::Render("OSMesaMakeCurrent failed".into()));
        }
        Ok(())
    }

    pub(super) fn release(&mut self) {
        // SAFETY: making no context current is always allowed.
        unsafe { (self.lib.make_current)(std::ptr::null_mut(), std::ptr::null_mut(), 0, 0, 0) };
    }

    pub(super) fn proc_address(&self, name: &CStr) -> Option<*const ()> {
        // SAFETY: name is NUL-terminated; the result is NULL or a GL function.
        let p = unsafe { (self.lib.get_proc_address)(name.as_ptr()) };
        (!p.is_null()).then_some(p as *const ())
    }
}

impl Drop for Context {
    fn drop(&mut self) {
        // SAFETY: raw was created by OSMesaCreateContextExt and is destroyed once.
        unsafe { (self.lib.destroy_context)(self.raw) };
    }
}
