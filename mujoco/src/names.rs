//! Kinds of named objects, and id lookup by name.

use mujoco_sys::mjtObj_;

/// The kinds of model objects that can be looked up by name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ObjKind {
    /// A body.
    Body,
    /// A joint.
    Joint,
    /// A geom.
    Geom,
    /// A site.
    Site,
    /// A sensor.
    Sensor,
    /// An actuator.
    Actuator,
    /// A camera.
    Camera,
    /// A light.
    Light,
    /// A material.
    Material,
    /// A texture.
    Texture,
    /// A mesh.
    Mesh,
    /// A tendon.
    Tendon,
}

impl ObjKind {
    pub(crate) fn raw(self) -> mjtObj_ {
        match self {
            ObjKind::Body => mjtObj_::mjOBJ_BODY,
            ObjKind::Joint => mjtObj_::mjOBJ_JOINT,
            ObjKind::Geom => mjtObj_::mjOBJ_GEOM,
            ObjKind::Site => mjtObj_::mjOBJ_SITE,
            ObjKind::Sensor => mjtObj_::mjOBJ_SENSOR,
            ObjKind::Actuator => mjtObj_::mjOBJ_ACTUATOR,
            ObjKind::Camera => mjtObj_::mjOBJ_CAMERA,
            ObjKind::Light => mjtObj_::mjOBJ_LIGHT,
            ObjKind::Material => mjtObj_::mjOBJ_MATERIAL,
            ObjKind::Texture => mjtObj_::mjOBJ_TEXTURE,
            ObjKind::Mesh => mjtObj_::mjOBJ_MESH,
            ObjKind::Tendon => mjtObj_::mjOBJ_TENDON,
        }
    }

    /// The lower-case name used in messages ("body", "joint", ...).
    pub fn label(self) -> &'static str {
        match self {
            ObjKind::Body => "body",
            ObjKind::Joint => "joint",
            ObjKind::Geom => "geom",
            ObjKind::Site => "site",
            ObjKind::Sensor => "sensor",
            ObjKind::Actuator => "actuator",
            ObjKind::Camera => "camera",
            ObjKind::Light => "light",
            ObjKind::Material => "material",
            ObjKind::Texture => "texture",
            ObjKind::Mesh => "mesh",
            ObjKind::Tendon => "tendon",
        }
    }
}
