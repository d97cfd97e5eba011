//! [`Renderer`]: offscreen rendering into RGB bytes, on the process's GL backend
//! ([`crate::gl`]: OSMesa, or EGL on a GPU or Mesa's surfaceless platform).
//!
//! The renderer owns its GL context, which is made current on the calling thread
//! before each use; keep one renderer per rendering thread. The default options
//! reproduce dm_control's `physics.render()` look: the model's offscreen buffer
//! (640×480 unless the XML says otherwise), its shadow map size (2048 in DMC) and
//! 4× multisampling. Those settings dominate the cost of a frame, so they are
//! options ([`RenderOptions::fast`] for a cheaper look).

use mujoco_sys as sys;

use crate::data::Data;
use crate::error::{Error, Result};
use crate::gl::{self, GlBackend};
use crate::guard;
use crate::model::Model;
use crate::names::ObjKind;

/// The largest frame or offscreen-buffer side rendered (Mesa's `SWRAST_MAX_WIDTH` and
/// `SWRAST_MAX_HEIGHT`, and GPUs' usual texture limit). Larger sizes are refused before
/// anything is allocated: a 100 000-pixel side would otherwise ask for 160 GB for OSMesa's
/// framebuffer and abort the process.
pub const MAX_RENDER_SIDE: u32 = 16384;

/// Refuses a `what` of `w`×`h` pixels beyond [`MAX_RENDER_SIDE`].
fn check_side(what: &str, w: u32, h: u32) -> Result<()> {
    if w > MAX_RENDER_SIDE || h > MAX_RENDER_SIDE {
        return Err(Error::Render(format!(
            "{what} {w}x{h} is larger than rendered here ({MAX_RENDER_SIDE} pixels a side, Mesa's limit); \
             ask for a smaller size"
        )));
    }
    Ok(())
}

/// `len` copies of `zero`, or an error naming `what` when the memory is not there (instead of
/// the allocator's abort).
fn try_filled<T: Clone>(len: usize, zero: T, what: &str) -> Result<Vec<T>> {
    let mut v = Vec::new();
    v.try_reserve_exact(len).map_err(|_| {
        Error::Render(format!(
            "{what} needs {} MB, which cannot be allocated; ask for a smaller size",
            (len as u128 * std::mem::size_of::<T>() as u128) >> 20
        ))
    })?;
    v.resize(len, zero);
    Ok(v)
}

/// Which camera to render from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Camera {
    /// A camera defined in the model, by id (dm_control's `camera_id`).
    Fixed(usize),
    /// MuJoCo's default free camera looking at the model (dm_control's `camera_id=-1`).
    Free,
}

impl Camera {
    /// The model camera named `name`.
    pub fn by_name(model: &Model, name: &str) -> Result<Camera> {
        Ok(Camera::Fixed(model.id(ObjKind::Camera, name)?))
    }
}

/// How frames are rendered. `None` fields take the model's own `<visual>` settings.
#[derive(Debug, Clone, PartialEq)]
pub struct RenderOptions {
    /// Frame width in pixels.
    pub width: u32,
    /// Frame height in pixels.
    pub height: u32,
    /// Offscreen framebuffer size; `None`: the model's `offwidth`×`offheight`.
    /// Frames larger than the buffer are refused.
    pub offscreen: Option<(u32, u32)>,
    /// Shadow map size; `None`: the model's `shadowsize`.
    pub shadow_size: Option<u32>,
    /// Multisamples of the offscreen buffer (0 = off); `None`: the model's `offsamples`.
    pub multisamples: Option<u32>,
    /// Draw shadows.
    pub shadows: bool,
    /// Draw reflections (DMC floors have reflectance 0.2).
    pub reflections: bool,
    /// Capacity of the scene in geoms.
    pub max_geom: usize,
}

impl RenderOptions {
    /// dm_control's look at `width`×`height`.
    pub fn new(width: u32, height: u32) -> RenderOptions {
        RenderOptions {
            width,
            height,
            offscreen: None,
            shadow_size: None,
            multisamples: None,
            shadows: true,
            reflections: true,
            max_geom: 10_000,
        }
    }

    /// A cheaper look: a buffer of exactly the frame size, no multisampling and no
    /// shadows. Several times faster on a CPU; pixels differ from dm_control's.
    pub fn fast(width: u32, height: u32) -> RenderOptions {
        RenderOptions {
            offscreen: Some((width, height)),
            multisamples: Some(0),
            shadows: false,
            ..RenderOptions::new(width, height)
        }
    }

    /// Bytes of one RGB frame.
    pub fn frame_len(&self) -> usize {
        self.width as usize * self.height as usize * 3
    }
}

/// What a renderer's GL resources were made from, to refuse another model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct ModelShape {
    ngeom: i32,
    nmat: i32,
    ntex: i32,
    nmesh: i32,
    nskin: i32,
    nhfield: i32,
    ncam: i32,
}

impl ModelShape {
    fn of(m: &sys::mjModel) -> ModelShape {
        ModelShape {
            ngeom: m.ngeom,
            nmat: m.nmat,
            ntex: m.ntex,
            nmesh: m.nmesh,
            nskin: m.nskin,
            nhfield: m.nhfield,
            ncam: m.ncam,
        }
    }
}

/// An offscreen renderer for one model.
pub struct Renderer {
    gl: gl::Context,
    context: Box<sys::mjrContext>,
    scene: Box<sys::mjvScene>,
    option: Box<sys::mjvOption>,
    options: RenderOptions,
    shape: ModelShape,
    /// MuJoCo reads pixels bottom row first; frames are flipped from here.
    bottom_up: Vec<u8>,
}

// SAFETY: the GL context and MuJoCo's GPU-side state are only touched through
// `&mut self`, and the context is made current on the calling thread before every
// use, so moving the renderer to another thread is sound (it must not be used from
// two threads at once, which `&mut` already forbids).
unsafe impl Send for Renderer {}

impl Renderer {
    /// Creates a GL context and uploads the model's meshes and textures.
    pub fn new(model: &Model, options: RenderOptions) -> Result<Renderer> {
        guard::install();
        if options.width == 0 || options.height == 0 {
            return Err(Error::Render(format!(
                "frame size {}x{} must be positive",
                options.width, options.height
            )));
        }
        check_side("frame", options.width, options.height)?;
        // Before the cast to MuJoCo's i32 below, which would wrap sides above i32::MAX.
        if let Some((w, h)) = options.offscreen {
            check_side("offscreen buffer", w, h)?;
        }
        // The model's visual settings decide the buffer, shadow map and multisampling in
        // mjr_makeContext; overrides go into a shallow copy of the model struct so the
        // shared model is not touched.
        let mut vis_model: sys::mjModel = *model.raw();
        if let Some((w, h)) = options.offscreen {
            vis_model.vis.global.offwidth = w as i32;
            vis_model.vis.global.offheight = h as i32;
        }
        if let Some(s) = options.shadow_size {
            vis_model.vis.quality.shadowsize = s as i32;
        }
        if let Some(s) = options.multisamples {
            vis_model.vis.quality.offsamples = s as i32;
        }
        let window_size = (
            vis_model.vis.global.offwidth.max(1),
            vis_model.vis.global.offheight.max(1),
        );
        check_side(
            "offscreen buffer (<visual><global offwidth offheight>)",
            window_size.0 as u32,
            window_size.1 as u32,
        )?;
        let bottom_up = try_filled(options.frame_len(), 0u8, "the frame buffer")?;
        let gl = gl::Context::new(window_size)?;
        let mut r = Renderer {
            gl,
            // SAFETY: these are plain C structs for which zero bytes are valid; the
            // mjv/mjr default functions below initialise them.
            context: unsafe { Box::<sys::mjrContext>::new_zeroed().assume_init() },
            scene: unsafe { Box::<sys::mjvScene>::new_zeroed().assume_init() },
            option: unsafe { Box::<sys::mjvOption>::new_zeroed().assume_init() },
            bottom_up,
            shape: ModelShape::of(model.raw()),
            options,
        };
        r.gl.make_current()?;
        // SAFETY: the context is current; the structs are valid; vis_model is a bitwise
        // copy of a live model whose arrays mjr_makeContext only reads, and it is dropped
        // without freeing them.
        unsafe {
            sys::mjv_defaultOption(r.option.as_mut());
            sys::mjv_defaultScene(r.scene.as_mut());
            sys::mjr_defaultContext(r.context.as_mut());
            let max_geom = i32::try_from(r.options.max_geom).unwrap_or(i32::MAX);
            guard::check(
                sys::mjguard_make_scene(model.as_ptr(), r.scene.as_mut(), max_geom),
                "mjv_makeScene",
            )?;
            guard::check(
                sys::mjguard_make_context(
                    &vis_model,
                    r.context.as_mut(),
                    sys::mjtFontScale_::mjFONTSCALE_150 as i32,
                ),
                "mjr_makeContext",
            )?;
            guard::check(
                sys::mjguard_set_buffer(
                    sys::mjtFramebuffer_::mjFB_OFFSCREEN as i32,
                    r.context.as_mut(),
                ),
                "mjr_setBuffer",
            )?;
        }
        r.scene.flags[sys::mjtRndFlag_::mjRND_SHADOW as usize] = r.options.shadows as u8;
        r.scene.flags[sys::mjtRndFlag_::mjRND_REFLECTION as usize] = r.options.reflections as u8;
        let (ow, oh) = (r.context.offWidth, r.context.offHeight);
        if r.options.width as i32 > ow || r.options.height as i32 > oh {
            return Err(Error::Render(format!(
                "frame {}x{} is larger than the offscreen buffer {ow}x{oh}; raise <visual><global offwidth offheight> \
                 in the model or RenderOptions::offscreen",
                r.options.width, r.options.height
            )));
        }
        Ok(r)
    }

    /// The options this renderer was made with.
    pub fn options(&self) -> &RenderOptions {
        &self.options
    }

    /// The offscreen buffer size MuJoCo actually allocated.
    pub fn offscreen_size(&self) -> (u32, u32) {
        (self.context.offWidth as u32, self.context.offHeight as u32)
    }

    /// The process's GL backend, which this renderer's context belongs to.
    pub fn backend(&self) -> GlBackend {
        // A renderer exists, so a backend is loaded.
        gl::loaded_backend().unwrap_or(GlBackend::OsMesa)
    }

    /// The GL implementation drawing the frames (`GL_RENDERER`, e.g. "llvmpipe (LLVM 15.0.6,
    /// 256 bits)" or a GPU's name).
    pub fn gl_renderer(&mut self) -> Result<String> {
        self.gl.renderer_name()
    }

    /// Renders `data` from `camera` into `out` (RGB, top row first, `width*height*3`
    /// bytes). Allocates nothing.
    pub fn render(&mut self, data: &mut Data, camera: Camera, out: &mut [u8]) -> Result<()> {
        self.draw(data, camera)?;
        self.read_into(out)
    }

    /// Renders into MuJoCo's buffer without reading the pixels back (for timing the two
    /// halves separately; [`Renderer::read_into`] reads the frame).
    pub fn draw(&mut self, data: &mut Data, camera: Camera) -> Result<()> {
        if ModelShape::of(data.model().raw()) != self.shape {
            return Err(Error::Render(
                "this renderer was made for a different model".into(),
            ));
        }
        let mut cam = sys::mjvCamera::default();
        // SAFETY: mjv_defaultCamera initialises the struct.
        unsafe { sys::mjv_defaultCamera(&mut cam) };
        match camera {
            Camera::Fixed(id) => {
                let count = data.model().count(ObjKind::Camera);
                if id >= count {
                    return Err(Error::BadId {
                        kind: "camera",
                        id,
                        count,
                    });
                }
                cam.type_ = sys::mjtCamera_::mjCAMERA_FIXED as i32;
                cam.fixedcamid = id as i32;
            }
            Camera::Free => {
                cam.type_ = sys::mjtCamera_::mjCAMERA_FREE as i32;
                // SAFETY: valid model and camera.
                unsafe { sys::mjv_defaultFreeCamera(data.model().raw(), &mut cam) };
            }
        }
        self.gl.make_current()?;
        let rect = self.rect();
        let model = data.model().as_ptr();
        // SAFETY: the context is current; model, data, option, camera and scene are valid
        // and the scene was made for this model (checked above). mjv_updateScene takes the
        // model as const and only reads it.
        unsafe {
            guard::check(
                sys::mjguard_update_scene(
                    model,
                    data.as_mut_ptr(),
                    self.option.as_ref(),
                    &mut cam,
                    self.scene.as_mut(),
                ),
                "mjv_updateScene",
            )?;
            guard::check(
                sys::mjguard_render(rect, self.scene.as_mut(), self.context.as_ref()),
                "mjr_render",
            )
        }
    }

    /// Reads the last drawn frame into `out` (RGB, top row first).
    pub fn read_into(&mut self, out: &mut [u8]) -> Result<()> {
        let len = self.options.frame_len();
        if out.len() != len {
            return Err(Error::BadLength {
                what: "frame buffer",
                got: out.len(),
                expected: len,
            });
        }
        self.gl.make_current()?;
        let rect = self.rect();
        // SAFETY: bottom_up holds width*height*3 bytes, as mjr_readPixels writes for rect.
        unsafe {
            guard::check(
                sys::mjguard_read_pixels(self.bottom_up.as_mut_ptr(), rect, self.context.as_ref()),
                "mjr_readPixels",
            )?;
        }
        let row = self.options.width as usize * 3;
        for (dst, src) in out
            .chunks_exact_mut(row)
            .zip(self.bottom_up.chunks_exact(row).rev())
        {
            dst.copy_from_slice(src);
        }
        Ok(())
    }

    fn rect(&self) -> sys::mjrRect {
        sys::mjrRect {
            left: 0,
            bottom: 0,
            width: self.options.width as i32,
            height: self.options.height as i32,
        }
    }
}

impl Drop for Renderer {
    fn drop(&mut self) {
        // GL objects must be freed with their context current.
        let current = self.gl.make_current().is_ok();
        // SAFETY: scene and context were initialised by mjv_defaultScene/mjr_defaultContext
        // (free is safe on default-initialised ones); the GL context is destroyed after
        // this, when the field drops.
        unsafe {
            if current {
                sys::mjr_freeContext(self.context.as_mut());
            }
            sys::mjv_freeScene(self.scene.as_mut());
        }
        self.gl.release();
    }
}
