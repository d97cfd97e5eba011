//! EGL, headless (`libEGL.so.1`: glvnd's loader with a vendor — a GPU driver's, or Mesa's
//! `libegl-mesa0`), opened at run time. No window system: contexts are made current with no
//! surface (`EGL_KHR_surfaceless_context`) and MuJoCo draws into its own framebuffer object.
//!
//! The display is a GPU driver's device from `eglQueryDevicesEXT` (as dm_control's EGL
//! backend picks it; Mesa's software device is skipped, it is what the surfaceless platform
//! gives) or Mesa's surfaceless platform, which rasterises with llvmpipe like OSMesa.

use std::ffi::{c_char, c_void, CStr};

use super::{function, open_first, open_global, open_local, GlBackend};
use crate::error::{Error, Result};

/// Names tried in order (glvnd's soname, the development symlink).
const LIBRARY_NAMES: [&str; 2] = ["libEGL.so.1", "libEGL.so"];
/// Overrides the names above with one path or name.
const LIBRARY_ENV: &str = "D3RQ_EGL_LIBRARY";
/// Picks one device by its index in `eglQueryDevicesEXT`'s list (dm_control's
/// `MUJOCO_EGL_DEVICE_ID`), e.g. one GPU per actor process.
const DEVICE_ENV: &str = "D3RQ_EGL_DEVICE";
/// The most devices asked for.
const MAX_DEVICES: usize = 32;

type EglBoolean = u32;
type Handle = *mut c_void;

const EGL_NONE: i32 = 0x3038;
const EGL_EXTENSIONS: i32 = 0x3055;
const EGL_DRM_DEVICE_FILE_EXT: i32 = 0x3233;
const EGL_OPENGL_API: u32 = 0x30A2;
const EGL_PLATFORM_DEVICE_EXT: u32 = 0x313F;
const EGL_PLATFORM_SURFACELESS_MESA: u32 = 0x31DD;
/// RGBA8, depth 24, stencil 8, pbuffer-capable, desktop OpenGL: dm_control's EGL config.
const CONFIG_ATTRIBUTES: [i32; 19] = [
    0x3024, 8, // EGL_RED_SIZE
    0x3023, 8, // EGL_GREEN_SIZE
    0x3022, 8, // EGL_BLUE_SIZE
    0x3021, 8, // EGL_ALPHA_SIZE
    0x3025, 24, // EGL_DEPTH_SIZE
    0x3026, 8, // EGL_STENCIL_SIZE
    0x3033, 0x0001, // EGL_SURFACE_TYPE: EGL_PBUFFER_BIT
    0x3040, 0x0008, // EGL_RENDERABLE_TYPE: EGL_OPENGL_BIT
    0x303F, 0x308E, // EGL_COLOR_BUFFER_TYPE: EGL_RGB_BUFFER
    EGL_NONE,
];

/// Where the display may come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Platform {
    /// A GPU driver's device, else Mesa's surfaceless platform (`D3RQ_GL=egl`).
    DeviceElseSurfaceless,
    /// A GPU driver's device only (`auto`'s first try).
    DeviceOnly,
    /// Mesa's surfaceless platform only (`auto`'s last try).
    SurfacelessOnly,
}

/// The functions we call; the last three are extensions, found through eglGetProcAddress.
struct Functions {
    get_proc_address: unsafe extern "C" fn(*const c_char) -> *const c_void,
    get_error: unsafe extern "C" fn() -> i32,
    query_string: unsafe extern "C" fn(Handle, i32) -> *const c_char,
    initialize: unsafe extern "C" fn(Handle, *mut i32, *mut i32) -> EglBoolean,
    choose_config:
        unsafe extern "C" fn(Handle, *const i32, *mut Handle, i32, *mut i32) -> EglBoolean,
    bind_api: unsafe extern "C" fn(u32) -> EglBoolean,
    create_context: unsafe extern "C" fn(Handle, Handle, Handle, *const i32) -> Handle,
    destroy_context: unsafe extern "C" fn(Handle, Handle) -> EglBoolean,
    make_current: unsafe extern "C" fn(Handle, Handle, Handle, Handle) -> EglBoolean,
    get_current_context: unsafe extern "C" fn() -> Handle,
    get_platform_display: Option<unsafe extern "C" fn(u32, Handle, *const i32) -> Handle>,
    query_devices: Option<unsafe extern "C" fn(i32, *mut Handle, *mut i32) -> EglBoolean>,
    query_device_string: Option<unsafe extern "C" fn(Handle, i32) -> *const c_char>,
}

/// An initialised EGL display with its config, kept for the life of the process.
pub(super) struct Egl {
    f: Functions,
    display: Handle,
    config: Handle,
    backend: GlBackend,
    _library: libloading::Library,
}

// SAFETY: EGL displays and configs are process-wide handles, and EGL's functions are
// thread-safe (EGL 1.4 §2.7); contexts are only current on one thread at a time (Context is
// used through &mut).
unsafe impl Send for Egl {}
// SAFETY: as above; &Egl only reads the handles and calls thread-safe functions.
unsafe impl Sync for Egl {}

impl Egl {
    /// Opens libEGL and initialises a display from `platform`, or says why not.
    pub(super) fn load(platform: Platform) -> Result<Egl> {
        let (name, library) = open_library()?;
        // SAFETY: each type is the function's signature in EGL/egl.h and EGL/eglext.h.
        let f = unsafe { Functions::load(&library, &name)? };
        let client = f.client_extensions();
        let (display, backend) = match platform {
            Platform::DeviceOnly => f.device_display(&client)?,
            Platform::SurfacelessOnly => {
                (f.surfaceless_display(&client)?, GlBackend::EglSurfaceless)
            }
            Platform::DeviceElseSurfaceless => match f.device_display(&client) {
                Ok(found) => found,
                Err(device) => match f.surfaceless_display(&client) {
                    Ok(d) => (d, GlBackend::EglSurfaceless),
                    Err(surfaceless) => {
                        return Err(Error::Render(format!(
                            "{}; {}",
                            super::strip(device),
                            super::strip(surfaceless)
                        )))
                    }
                },
            },
        };
        let config = f.config(display)?;
        // Committed: now the library's symbols go into the global scope, where MuJoCo's GL
        // loader finds eglGetProcAddress (it was opened privately to probe).
        let library = open_global(&name)
            .map_err(|e| Error::Render(format!("could not reopen {name}: {e}")))?;
        Ok(Egl {
            f,
            display,
            config,
            backend,
            _library: library,
        })
    }

    pub(super) fn backend(&self) -> GlBackend {
        self.backend.clone()
    }

    /// A new desktop-OpenGL context on the display (compatibility profile, which MuJoCo 2.2's
    /// fixed-function renderer needs).
    pub(super) fn context(&'static self) -> Result<Context> {
        // SAFETY: display and config are initialised; the attribute list is EGL_NONE-terminated.
        let raw = unsafe {
            self.f.bind_api_checked()?;
            (self.f.create_context)(
                self.display,
                self.config,
                std::ptr::null_mut(),
                [EGL_NONE].as_ptr(),
            )
        };
        if raw.is_null() {
            return Err(Error::Render(format!(
                "eglCreateContext failed ({})",
                self.f.error_name()
            )));
        }
        Ok(Context { egl: self, raw })
    }
}

fn open_library() -> Result<(String, libloading::Library)> {
    open_first(LIBRARY_ENV, &LIBRARY_NAMES, open_local).map_err(|(names, errors)| {
        Error::Render(format!(
            "EGL is not installed: could not open {names} ({errors}). Install it with `sudo \
             apt-get install libegl1 libegl-mesa0` (or a GPU driver's EGL), point {LIBRARY_ENV} \
             at the library, or render with OSMesa (D3RQ_GL=osmesa)"
        ))
    })
}

/// A NUL-terminated C string as text ("" for NULL).
///
/// # Safety
/// `p` is NULL or points to a NUL-terminated string.
unsafe fn text(p: *const c_char) -> String {
    if p.is_null() {
        String::new()
    } else {
        // SAFETY: the caller's guarantee.
        unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
    }
}

impl Functions {
    /// # Safety
    /// `library` is an EGL library.
    unsafe fn load(library: &libloading::Library, name: &str) -> Result<Functions> {
        // SAFETY: the signatures are EGL's (egl.h).
        let get_proc_address: unsafe extern "C" fn(*const c_char) -> *const c_void =
            unsafe { function(library, name, "eglGetProcAddress")? };
        let extension = |symbol: &CStr| {
            // SAFETY: symbol is NUL-terminated; the result is NULL or the function.
            let p = unsafe { get_proc_address(symbol.as_ptr()) };
            (!p.is_null()).then_some(p)
        };
        // SAFETY: each extension pointer is cast to its signature in eglext.h.
        unsafe {
            Ok(Functions {
                get_proc_address,
                get_error: function(library, name, "eglGetError")?,
                query_string: function(library, name, "eglQueryString")?,
                initialize: function(library, name, "eglInitialize")?,
                choose_config: function(library, name, "eglChooseConfig")?,
                bind_api: function(library, name, "eglBindAPI")?,
                create_context: function(library, name, "eglCreateContext")?,
                destroy_context: function(library, name, "eglDestroyContext")?,
                make_current: function(library, name, "eglMakeCurrent")?,
                get_current_context: function(library, name, "eglGetCurrentContext")?,
                get_platform_display: extension(c"eglGetPlatformDisplayEXT")
                    .map(|p| std::mem::transmute::<*const c_void, _>(p)),
                query_devices: extension(c"eglQueryDevicesEXT")
                    .map(|p| std::mem::transmute::<*const c_void, _>(p)),
                query_device_string: extension(c"eglQueryDeviceStringEXT")
                    .map(|p| std::mem::transmute::<*const c_void, _>(p)),
            })
        }
    }

    /// The last EGL error as hex, for messages.
    fn error_name(&self) -> String {
        // SAFETY: eglGetError has no preconditions.
        let code = unsafe { (self.get_error)() };
        format!("EGL error 0x{code:04X}")
    }

    /// The client extensions (`eglQueryString(EGL_NO_DISPLAY, EGL_EXTENSIONS)`), "" if none.
    fn client_extensions(&self) -> String {
        // SAFETY: EGL_NO_DISPLAY is allowed for client extensions; NULL means unsupported,
        // which leaves an error to clear.
        unsafe {
            let s = text((self.query_string)(std::ptr::null_mut(), EGL_EXTENSIONS));
            (self.get_error)();
            s
        }
    }

    /// The first GPU driver's device that initialises (or the one `D3RQ_EGL_DEVICE` names).
    fn device_display(&self, client: &str) -> Result<(Handle, GlBackend)> {
        let (Some(query_devices), Some(query_string), Some(get_display)) = (
            self.query_devices,
            self.query_device_string,
            self.get_platform_display,
        ) else {
            return Err(Error::Render(
                "this EGL has no device enumeration (EGL_EXT_device_enumeration)".into(),
            ));
        };
        if !has(client, "EGL_EXT_platform_device") {
            return Err(Error::Render(
                "this EGL has no device platform (EGL_EXT_platform_device)".into(),
            ));
        }
        let mut devices = [std::ptr::null_mut(); MAX_DEVICES];
        let mut count = 0i32;
        // SAFETY: devices holds MAX_DEVICES handles; count receives how many were written.
        let ok = unsafe { query_devices(MAX_DEVICES as i32, devices.as_mut_ptr(), &mut count) };
        if ok == 0 {
            return Err(Error::Render(format!(
                "eglQueryDevicesEXT failed ({})",
                self.error_name()
            )));
        }
        let devices = &devices[..count.clamp(0, MAX_DEVICES as i32) as usize];
        let wanted = match std::env::var(DEVICE_ENV) {
            Ok(v) if !v.trim().is_empty() => Some(v.trim().parse::<usize>().map_err(|_| {
                Error::Render(format!(
                    "{DEVICE_ENV}={v} is not a device index (0, 1, ...)"
                ))
            })?),
            _ => None,
        };
        if let Some(w) = wanted {
            if w >= devices.len() {
                return Err(Error::Render(format!(
                    "{DEVICE_ENV}={w}, but EGL lists {} device(s)",
                    devices.len()
                )));
            }
        }
        let mut tried = Vec::new();
        for (index, &device) in devices.iter().enumerate() {
            if wanted.is_some_and(|w| w != index) {
                continue;
            }
            // SAFETY: device came from eglQueryDevicesEXT.
            let extensions = unsafe { text(query_string(device, EGL_EXTENSIONS)) };
            if has(&extensions, "EGL_MESA_device_software") {
                tried.push(format!("device {index} is Mesa's software device"));
                continue;
            }
            let node = has(&extensions, "EGL_EXT_device_drm")
                // SAFETY: the device supports the DRM query.
                .then(|| unsafe { text(query_string(device, EGL_DRM_DEVICE_FILE_EXT)) })
                .filter(|s| !s.is_empty());
            // SAFETY: a device handle with no attributes is what the device platform takes.
            let display =
                unsafe { get_display(EGL_PLATFORM_DEVICE_EXT, device, [EGL_NONE].as_ptr()) };
            match self.initialize(display) {
                Ok(()) => return Ok((display, GlBackend::EglDevice { index, node })),
                Err(e) => tried.push(format!("device {index}: {}", super::strip(e))),
            }
        }
        Err(Error::Render(if tried.is_empty() {
            "EGL lists no GPU device".into()
        } else {
            format!("no GPU device initialised ({})", tried.join("; "))
        }))
    }

    /// Mesa's surfaceless platform.
    fn surfaceless_display(&self, client: &str) -> Result<Handle> {
        let Some(get_display) = self.get_platform_display else {
            return Err(Error::Render(
                "this EGL has no platform displays (EGL_EXT_platform_base)".into(),
            ));
        };
        if !has(client, "EGL_MESA_platform_surfaceless") {
            return Err(Error::Render(
                "this EGL has no surfaceless platform (EGL_MESA_platform_surfaceless; \
                 install libegl-mesa0)"
                    .into(),
            ));
        }
        // SAFETY: the surfaceless platform takes EGL_DEFAULT_DISPLAY (NULL) and no attributes.
        let display = unsafe {
            get_display(
                EGL_PLATFORM_SURFACELESS_MESA,
                std::ptr::null_mut(),
                [EGL_NONE].as_ptr(),
            )
        };
        self.initialize(display).map_err(|e| {
            Error::Render(format!("Mesa's surfaceless platform: {}", super::strip(e)))
        })?;
        Ok(display)
    }

    fn initialize(&self, display: Handle) -> Result<()> {
        if display.is_null() {
            return Err(Error::Render(format!(
                "no EGL display ({})",
                self.error_name()
            )));
        }
        let (mut major, mut minor) = (0, 0);
        // SAFETY: display is a display handle; initialising twice is allowed.
        if unsafe { (self.initialize)(display, &mut major, &mut minor) } == 0 {
            return Err(Error::Render(format!(
                "eglInitialize failed ({})",
                self.error_name()
            )));
        }
        Ok(())
    }

    /// The first config with dm_control's attributes, and desktop GL bound.
    fn config(&self, display: Handle) -> Result<Handle> {
        let mut config = std::ptr::null_mut();
        let mut count = 0;
        // SAFETY: display is initialised; the list is EGL_NONE-terminated; one config fits.
        let ok = unsafe {
            (self.choose_config)(
                display,
                CONFIG_ATTRIBUTES.as_ptr(),
                &mut config,
                1,
                &mut count,
            )
        };
        if ok == 0 || count < 1 {
            return Err(Error::Render(format!(
                "the EGL display has no RGBA8, depth-24, stencil-8 desktop-OpenGL config ({})",
                self.error_name()
            )));
        }
        // SAFETY: no preconditions.
        unsafe { self.bind_api_checked()? };
        Ok(config)
    }

    /// Binds desktop OpenGL on the calling thread (EGL's bound API is per thread).
    ///
    /// # Safety
    /// None beyond EGL being loaded.
    unsafe fn bind_api_checked(&self) -> Result<()> {
        // SAFETY: eglBindAPI has no preconditions.
        if unsafe { (self.bind_api)(EGL_OPENGL_API) } == 0 {
            return Err(Error::Render(format!(
                "this EGL has no desktop OpenGL (eglBindAPI failed, {})",
                self.error_name()
            )));
        }
        Ok(())
    }
}

/// `extension` is one of the space-separated names in `list`.
fn has(list: &str, extension: &str) -> bool {
    list.split_ascii_whitespace().any(|e| e == extension)
}

/// One EGL context on the process's display.
pub(crate) struct Context {
    egl: &'static Egl,
    raw: Handle,
}

impl Context {
    pub(super) fn make_current(&mut self) -> Result<()> {
        let f = &self.egl.f;
        // SAFETY: raw is a live context of egl.display; with no surfaces, EGL 1.5 /
        // EGL_KHR_surfaceless_context allow it to be current (MuJoCo draws into its FBO).
        unsafe {
            // eglGetCurrentContext answers for the thread's bound API (OpenGL ES until a
            // thread binds another), so a new thread falls through to binding below.
            if (f.get_current_context)() == self.raw {
                return Ok(());
            }
            self.egl.f.bind_api_checked()?;
            let null = std::ptr::null_mut();
            if (f.make_current)(self.egl.display, null, null, self.raw) == 0 {
                let error = f.error_name();
                return Err(Error::Render(format!("eglMakeCurrent failed ({error})")));
            }
        }
        Ok(())
    }

    pub(super) fn release(&mut self) {
        let null = std::ptr::null_mut();
        // SAFETY: releasing the thread's context is always allowed.
        unsafe { (self.egl.f.make_current)(self.egl.display, null, null, null) };
    }

    pub(super) fn proc_address(&self, name: &CStr) -> Option<*const ()> {
        // SAFETY: name is NUL-terminated; the result is NULL or a GL function.
        let p = unsafe { (self.egl.f.get_proc_address)(name.as_ptr()) };
        (!p.is_null()).then_some(p as *const ())
    }
}

impl Drop for Context {
    fn drop(&mut self) {
        // SAFETY: raw is a context of display, destroyed once (after being released).
        unsafe {
            if (self.egl.f.destroy_context)(self.egl.display, self.raw) == 0 {
                // Clear the error, so that a later call's message does not report it.
                (self.egl.f.get_error)();
            }
        }
    }
}
