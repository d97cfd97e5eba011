//! [`Model`]: a compiled MuJoCo model (`mjModel`), loaded from MJCF XML.

use std::ffi::{c_char, CStr, CString};
use std::path::Path;
use std::ptr::NonNull;
use std::sync::Mutex;

use mujoco_sys as sys;

use crate::error::{Error, Result};
use crate::guard;
use crate::names::ObjKind;

/// MuJoCo 2.2's compiler swaps the global error handlers while it runs, so two
/// compilations at once on different threads would race: loads are serialised.
static LOAD_LOCK: Mutex<()> = Mutex::new(());

/// Size of the buffer that receives MuJoCo's load error message.
const ERROR_BUF: usize = 2048;

/// A compiled MuJoCo model.
///
/// Read-only use can be shared between threads (`Arc<Model>`); the few edits the
/// DMC tasks make at reset (target positions, colours, damping) go through the
/// `*_mut` accessors on an unshared model.
pub struct Model {
    raw: NonNull<sys::mjModel>,
}

// SAFETY: mjModel is a plain block of memory owned by this value. MuJoCo never
// mutates a model through a `const mjModel*`, which is how every simulation and
// rendering call receives it, so shared references may be used from many threads;
// mutation requires `&mut Model`.
unsafe impl Send for Model {}
// SAFETY: see above: `&Model` only ever reaches MuJoCo as `const mjModel*`.
unsafe impl Sync for Model {}

impl Drop for Model {
    fn drop(&mut self) {
        // SAFETY: raw was allocated by MuJoCo (mj_loadXML / mj_copyModel) and is freed once.
        unsafe { sys::mj_deleteModel(self.raw.as_ptr()) }
    }
}

impl Clone for Model {
    /// A deep copy (`mj_copyModel`), e.g. for an environment that edits its model.
    fn clone(&self) -> Self {
        self.try_clone()
            .expect("mj_copyModel failed: out of memory")
    }
}

impl std::fmt::Debug for Model {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Model")
            .field("nq", &self.nq())
            .field("nv", &self.nv())
            .field("nu", &self.nu())
            .field("nbody", &self.nbody())
            .finish()
    }
}

impl Model {
    /// Loads and compiles an MJCF file. Includes resolve relative to the file's folder.
    pub fn from_xml_path(path: impl AsRef<Path>) -> Result<Model> {
        let path = path.as_ref();
        if let Err(e) = std::fs::metadata(path) {
            return Err(Error::Unreadable {
                path: path.to_path_buf(),
                reason: e.to_string(),
            });
        }
        let c_path = CString::new(path.to_string_lossy().as_bytes())
            .map_err(|_| Error::Nul("model path"))?;
        Self::load(&c_path, None, &path.display().to_string())
    }

    /// Compiles MJCF given as a string. `include_dir` is the folder that relative
    /// `<include file=...>` and asset paths resolve against (for DMC models, `xml/`).
    pub fn from_xml_str(xml: &str, include_dir: impl AsRef<Path>) -> Result<Model> {
        guard::install();
        if xml.as_bytes().contains(&0) {
            return Err(Error::Nul("model XML"));
        }
        let dir = include_dir.as_ref();
        let dir = std::fs::canonicalize(dir).map_err(|e| Error::Unreadable {
            path: dir.to_path_buf(),
            reason: e.to_string(),
        })?;
        // The XML goes into MuJoCo's virtual file system under a file name inside
        // `include_dir`: MuJoCo finds the main file in the VFS by its bare name and
        // resolves includes against the name's folder, reading them from disk.
        let name = format!("d3rq-model-{}.xml", std::process::id());
        let full = dir.join(&name);
        let c_full = CString::new(full.to_string_lossy().as_bytes())
            .map_err(|_| Error::Nul("include dir"))?;
        let c_name = CString::new(name).map_err(|_| Error::Nul("model name"))?;
        let vfs = Vfs::with_file(&c_name, xml.as_bytes())?;
        Self::load(&c_full, Some(&vfs), "<string>")
    }

    fn load(path: &CStr, vfs: Option<&Vfs>, source_name: &str) -> Result<Model> {
        guard::install();
        let mut error = vec![0 as c_char; ERROR_BUF];
        let mut out: *mut sys::mjModel = std::ptr::null_mut();
        let _lock = LOAD_LOCK.lock().unwrap_or_else(|p| p.into_inner());
        let vfs_ptr = vfs.map_or(std::ptr::null(), |v| v.raw.as_ref() as *const sys::mjVFS);
        // SAFETY: all pointers are valid for the call; the error buffer has ERROR_BUF bytes.
        let rc = unsafe {
            sys::mjguard_load_xml(
                path.as_ptr(),
                vfs_ptr,
                error.as_mut_ptr(),
                ERROR_BUF as i32,
                &mut out,
            )
        };
        guard::check(rc, "mj_loadXML")?;
        // SAFETY: MuJoCo NUL-terminates the message within the buffer.
        let message = unsafe { CStr::from_ptr(error.as_ptr()) }
            .to_string_lossy()
            .trim()
            .to_string();
        match NonNull::new(out) {
            Some(raw) => Ok(Model { raw }),
            None => Err(Error::Load {
                source_name: source_name.to_string(),
                message,
            }),
        }
    }

    /// A deep copy, or an error if MuJoCo cannot allocate it.
    pub fn try_clone(&self) -> Result<Model> {
        let mut out: *mut sys::mjModel = std::ptr::null_mut();
        // SAFETY: self.raw is a valid model; out receives a new one.
        let rc = unsafe { sys::mjguard_copy_model(self.raw.as_ptr(), &mut out) };
        guard::check(rc, "mj_copyModel")?;
        NonNull::new(out)
            .map(|raw| Model { raw })
            .ok_or(Error::Mujoco {
                call: "mj_copyModel",
                message: "returned NULL".into(),
            })
    }

    /// The raw `mjModel`, for reading fields this wrapper does not expose.
    pub fn raw(&self) -> &sys::mjModel {
        // SAFETY: raw is valid for the lifetime of self.
        unsafe { self.raw.as_ref() }
    }

    /// The raw `mjModel`, mutable.
    ///
    /// # Safety
    /// The caller must not change sizes, free or replace arrays, or write values that
    /// break MuJoCo's invariants (e.g. out-of-range ids).
    pub unsafe fn raw_mut(&mut self) -> &mut sys::mjModel {
        // SAFETY: raw is valid and uniquely borrowed through &mut self.
        unsafe { self.raw.as_mut() }
    }

    pub(crate) fn as_ptr(&self) -> *const sys::mjModel {
        self.raw.as_ptr()
    }

    /// Looks up an object's id by name; an unknown name is an error that names it.
    pub fn id(&self, kind: ObjKind, name: &str) -> Result<usize> {
        let c_name = CString::new(name).map_err(|_| Error::Nul("object name"))?;
        // SAFETY: valid model and NUL-terminated name.
        let id = unsafe { sys::mj_name2id(self.as_ptr(), kind.raw() as i32, c_name.as_ptr()) };
        if id >= 0 {
            return Ok(id as usize);
        }
        let count = self.count(kind);
        let mut known: Vec<String> = (0..count)
            .filter_map(|i| self.name(kind, i))
            .map(str::to_string)
            .collect();
        if known.len() > 20 {
            known.truncate(20);
            known.push("...".into());
        }
        Err(Error::UnknownName {
            kind: kind.label(),
            name: name.to_string(),
            known: known.join(", "),
        })
    }

    /// The name of object `id` of `kind`, if it has one.
    pub fn name(&self, kind: ObjKind, id: usize) -> Option<&str> {
        if id >= self.count(kind) {
            return None;
        }
        // SAFETY: id is in range; MuJoCo returns NULL or a pointer into the model's names.
        let p = unsafe { sys::mj_id2name(self.as_ptr(), kind.raw() as i32, id as i32) };
        if p.is_null() {
            return None;
        }
        // SAFETY: a NUL-terminated string inside the model, which outlives &self.
        unsafe { CStr::from_ptr(p) }
            .to_str()
            .ok()
            .filter(|s| !s.is_empty())
    }

    /// How many objects of `kind` the model has.
    pub fn count(&self, kind: ObjKind) -> usize {
        let m = self.raw();
        let n = match kind {
            ObjKind::Body => m.nbody,
            ObjKind::Joint => m.njnt,
            ObjKind::Geom => m.ngeom,
            ObjKind::Site => m.nsite,
            ObjKind::Sensor => m.nsensor,
            ObjKind::Actuator => m.nu,
            ObjKind::Camera => m.ncam,
            ObjKind::Light => m.nlight,
            ObjKind::Material => m.nmat,
            ObjKind::Texture => m.ntex,
            ObjKind::Mesh => m.nmesh,
            ObjKind::Tendon => m.ntendon,
        };
        n.max(0) as usize
    }

    /// Id of the body named `name`.
    pub fn body_id(&self, name: &str) -> Result<usize> {
        self.id(ObjKind::Body, name)
    }
    /// Id of the joint named `name`.
    pub fn joint_id(&self, name: &str) -> Result<usize> {
        self.id(ObjKind::Joint, name)
    }
    /// Id of the geom named `name`.
    pub fn geom_id(&self, name: &str) -> Result<usize> {
        self.id(ObjKind::Geom, name)
    }
    /// Id of the site named `name`.
    pub fn site_id(&self, name: &str) -> Result<usize> {
        self.id(ObjKind::Site, name)
    }
    /// Id of the sensor named `name`.
    pub fn sensor_id(&self, name: &str) -> Result<usize> {
        self.id(ObjKind::Sensor, name)
    }
    /// Id of the actuator named `name`.
    pub fn actuator_id(&self, name: &str) -> Result<usize> {
        self.id(ObjKind::Actuator, name)
    }
    /// Id of the camera named `name`.
    pub fn camera_id(&self, name: &str) -> Result<usize> {
        self.id(ObjKind::Camera, name)
    }
    /// Id of the light named `name`.
    pub fn light_id(&self, name: &str) -> Result<usize> {
        self.id(ObjKind::Light, name)
    }

    /// The physics timestep in seconds.
    pub fn timestep(&self) -> f64 {
        self.raw().opt.timestep
    }

    /// Whether the integrator is RK4 (cartpole and acrobot use it; the rest Euler).
    pub fn is_rk4(&self) -> bool {
        self.raw().opt.integrator == sys::mjtIntegrator_::mjINT_RK4 as i32
    }

    /// Whether a `disableflags` bit is set.
    pub fn is_disabled(&self, flag: DisableFlag) -> bool {
        self.raw().opt.disableflags & flag.bit() != 0
    }

    /// Sets or clears a `disableflags` bit (dm_control disables actuation around resets).
    pub fn set_disabled(&mut self, flag: DisableFlag, disabled: bool) {
        // SAFETY: only the disable bit mask is changed, which MuJoCo reads at each call.
        let opt = unsafe { &mut self.raw_mut().opt };
        if disabled {
            opt.disableflags |= flag.bit();
        } else {
            opt.disableflags &= !flag.bit();
        }
    }

    /// Offscreen framebuffer size from `<visual><global offwidth offheight>`.
    pub fn offscreen_size(&self) -> (u32, u32) {
        let g = &self.raw().vis.global;
        (g.offwidth.max(0) as u32, g.offheight.max(0) as u32)
    }
}

/// Bits of `mjOption::disableflags` that the tasks use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DisableFlag {
    /// Actuator forces (dm_control disables them for the forward pass at reset).
    Actuation,
    /// Contacts.
    Contact,
    /// Gravity.
    Gravity,
    /// The warm start of the constraint solver.
    Warmstart,
}

impl DisableFlag {
    fn bit(self) -> i32 {
        use sys::mjtDisableBit_ as B;
        (match self {
            DisableFlag::Actuation => B::mjDSBL_ACTUATION,
            DisableFlag::Contact => B::mjDSBL_CONTACT,
            DisableFlag::Gravity => B::mjDSBL_GRAVITY,
            DisableFlag::Warmstart => B::mjDSBL_WARMSTART,
        }) as i32
    }
}

/// MuJoCo's virtual file system holding one in-memory file (the XML of a string model).
struct Vfs {
    raw: Box<sys::mjVFS>,
}

impl Vfs {
    fn with_file(name: &CStr, contents: &[u8]) -> Result<Vfs> {
        // mjVFS is ~2 MB (2000 fixed-size names), too big for the stack.
        // SAFETY: mjVFS is plain C data for which all-zero bytes are a valid value;
        // mj_defaultVFS then initialises it.
        let mut raw: Box<sys::mjVFS> = unsafe { Box::<sys::mjVFS>::new_zeroed().assume_init() };
        let size = i32::try_from(contents.len()).map_err(|_| Error::Load {
            source_name: "<string>".into(),
            message: "model XML larger than 2 GB".into(),
        })?;
        // SAFETY: raw is a valid mjVFS; name is NUL-terminated.
        let rc = unsafe {
            sys::mj_defaultVFS(raw.as_mut());
            sys::mj_makeEmptyFileVFS(raw.as_mut(), name.as_ptr(), size)
        };
        if rc != 0 {
            return Err(Error::Load {
                source_name: "<string>".into(),
                message: format!("mj_makeEmptyFileVFS failed ({rc})"),
            });
        }
        // SAFETY: the new file is the last one; MuJoCo allocated `size` bytes for it.
        unsafe {
            let idx = (raw.nfile - 1) as usize;
            let data = raw.filedata[idx] as *mut u8;
            std::ptr::copy_nonoverlapping(contents.as_ptr(), data, contents.len());
        }
        Ok(Vfs { raw })
    }
}

impl Drop for Vfs {
    fn drop(&mut self) {
        // SAFETY: frees the buffers MuJoCo allocated for the VFS files.
        unsafe { sys::mj_deleteVFS(self.raw.as_mut()) }
    }
}

/// Size fields of `mjModel`, as `usize`.
macro_rules! sizes {
    ($( $field:ident : $doc:literal ),* $(,)?) => {
        impl Model { $(
            #[doc = $doc]
            pub fn $field(&self) -> usize {
                self.raw().$field.max(0) as usize
            }
        )* }
    };
}

sizes!(
    nq: "Number of generalised coordinates (qpos).",
    nv: "Number of degrees of freedom (qvel).",
    nu: "Number of actuators (ctrl).",
    na: "Number of activation states (act).",
    nbody: "Number of bodies, including the world body.",
    njnt: "Number of joints.",
    ngeom: "Number of geoms.",
    nsite: "Number of sites.",
    ncam: "Number of cameras.",
    nlight: "Number of lights.",
    nmat: "Number of materials.",
    ntex: "Number of textures.",
    nmesh: "Number of meshes.",
    ntendon: "Number of tendons.",
    nsensor: "Number of sensors.",
    nsensordata: "Length of sensordata.",
    nmocap: "Number of mocap bodies.",
);
