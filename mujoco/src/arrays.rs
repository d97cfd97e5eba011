//! Typed slices over the arrays of [`Model`] and [`Data`], generated from one table
//! each: the field, its element type, and its length as (size field × width).

use crate::data::Data;
use crate::model::Model;

/// A slice over a MuJoCo array, or an empty slice when the array is absent.
///
/// # Safety
/// `ptr` must be null or point to `len` initialised elements that outlive `'a`.
unsafe fn slice<'a, T>(ptr: *const T, len: usize) -> &'a [T] {
    if ptr.is_null() || len == 0 {
        &[]
    } else {
        // SAFETY: guaranteed by the caller.
        unsafe { std::slice::from_raw_parts(ptr, len) }
    }
}

/// The mutable form of [`slice`].
///
/// # Safety
/// As for [`slice`], and the memory must not be aliased for `'a`.
unsafe fn slice_mut<'a, T>(ptr: *mut T, len: usize) -> &'a mut [T] {
    if ptr.is_null() || len == 0 {
        &mut []
    } else {
        // SAFETY: guaranteed by the caller.
        unsafe { std::slice::from_raw_parts_mut(ptr, len) }
    }
}

/// Read-only arrays: `field: type = size_field * width`.
macro_rules! read_only {
    ($owner:ty, $model:ident => $raw:ident; $( $field:ident : $ty:ty = $count:ident * $width:expr ),* $(,)?) => {
        impl $owner { $(
            #[doc = concat!("`", stringify!($field), "`: ", stringify!($count), " × ", stringify!($width), " values.")]
            pub fn $field(&self) -> &[$ty] {
                let $model = self.model_ref();
                let $raw = self.raw_ref();
                let len = $model.raw().$count.max(0) as usize * $width;
                // SAFETY: MuJoCo allocates this array with exactly `len` elements, owned by self.
                unsafe { slice($raw.$field as *const $ty, len) }
            }
        )* }
    };
}

/// Read-write arrays: `field / field_mut: type = size_field * width`.
macro_rules! read_write {
    ($owner:ty, $model:ident => $raw:ident; $( $field:ident / $field_mut:ident : $ty:ty = $count:ident * $width:expr ),* $(,)?) => {
        read_only!($owner, $model => $raw; $( $field : $ty = $count * $width ),*);
        impl $owner { $(
            #[doc = concat!("`", stringify!($field), "`, mutable: ", stringify!($count), " × ", stringify!($width), " values.")]
            pub fn $field_mut(&mut self) -> &mut [$ty] {
                let len = self.model_ref().raw().$count.max(0) as usize * $width;
                let ptr = self.raw_ref().$field;
                // SAFETY: MuJoCo allocates this array with exactly `len` elements, owned by
                // self, which is mutably borrowed for the slice's lifetime.
                unsafe { slice_mut(ptr, len) }
            }
        )* }
    };
}

impl Model {
    fn model_ref(&self) -> &Model {
        self
    }
    fn raw_ref(&self) -> &mujoco_sys::mjModel {
        self.raw()
    }
}

// The model values the DMC tasks write at reset.
read_write!(Model, m => r;
    body_pos / body_pos_mut: f64 = nbody * 3,
    body_quat / body_quat_mut: f64 = nbody * 4,
    geom_pos / geom_pos_mut: f64 = ngeom * 3,
    geom_size / geom_size_mut: f64 = ngeom * 3,
    geom_rgba / geom_rgba_mut: f32 = ngeom * 4,
    site_pos / site_pos_mut: f64 = nsite * 3,
    site_size / site_size_mut: f64 = nsite * 3,
    site_rgba / site_rgba_mut: f32 = nsite * 4,
    dof_damping / dof_damping_mut: f64 = nv * 1,
    light_pos / light_pos_mut: f64 = nlight * 3,
    light_dir / light_dir_mut: f64 = nlight * 3,
    mat_rgba / mat_rgba_mut: f32 = nmat * 4,
);

read_only!(Model, m => r;
    qpos0: f64 = nq * 1,
    body_parentid: i32 = nbody * 1,
    body_rootid: i32 = nbody * 1,
    body_jntnum: i32 = nbody * 1,
    body_jntadr: i32 = nbody * 1,
    body_dofnum: i32 = nbody * 1,
    body_dofadr: i32 = nbody * 1,
    body_geomnum: i32 = nbody * 1,
    body_geomadr: i32 = nbody * 1,
    body_mass: f64 = nbody * 1,
    body_subtreemass: f64 = nbody * 1,
    body_ipos: f64 = nbody * 3,
    body_iquat: f64 = nbody * 4,
    body_inertia: f64 = nbody * 3,
    jnt_type: i32 = njnt * 1,
    jnt_qposadr: i32 = njnt * 1,
    jnt_dofadr: i32 = njnt * 1,
    jnt_bodyid: i32 = njnt * 1,
    jnt_limited: u8 = njnt * 1,
    jnt_range: f64 = njnt * 2,
    jnt_pos: f64 = njnt * 3,
    jnt_axis: f64 = njnt * 3,
    jnt_stiffness: f64 = njnt * 1,
    dof_bodyid: i32 = nv * 1,
    dof_jntid: i32 = nv * 1,
    dof_armature: f64 = nv * 1,
    dof_frictionloss: f64 = nv * 1,
    geom_type: i32 = ngeom * 1,
    geom_contype: i32 = ngeom * 1,
    geom_conaffinity: i32 = ngeom * 1,
    geom_bodyid: i32 = ngeom * 1,
    geom_matid: i32 = ngeom * 1,
    geom_group: i32 = ngeom * 1,
    geom_quat: f64 = ngeom * 4,
    geom_friction: f64 = ngeom * 3,
    site_type: i32 = nsite * 1,
    site_bodyid: i32 = nsite * 1,
    site_quat: f64 = nsite * 4,
    cam_mode: i32 = ncam * 1,
    cam_bodyid: i32 = ncam * 1,
    cam_pos: f64 = ncam * 3,
    cam_quat: f64 = ncam * 4,
    cam_fovy: f64 = ncam * 1,
    light_directional: u8 = nlight * 1,
    light_castshadow: u8 = nlight * 1,
    actuator_trntype: i32 = nu * 1,
    actuator_trnid: i32 = nu * 2,
    actuator_ctrllimited: u8 = nu * 1,
    actuator_ctrlrange: f64 = nu * 2,
    actuator_gear: f64 = nu * 6,
    actuator_gainprm: f64 = nu * 10,
    actuator_biasprm: f64 = nu * 10,
    sensor_type: i32 = nsensor * 1,
    sensor_objtype: i32 = nsensor * 1,
    sensor_objid: i32 = nsensor * 1,
    sensor_dim: i32 = nsensor * 1,
    sensor_adr: i32 = nsensor * 1,
    sensor_cutoff: f64 = nsensor * 1,
    sensor_noise: f64 = nsensor * 1,
    tendon_range: f64 = ntendon * 2,
    tex_type: i32 = ntex * 1,
    tex_width: i32 = ntex * 1,
    tex_height: i32 = ntex * 1,
    tex_adr: i32 = ntex * 1,
    tex_rgb: u8 = ntexdata * 1,
    mat_texid: i32 = nmat * 1,
);

impl Data {
    fn model_ref(&self) -> &Model {
        self.model()
    }
    fn raw_ref(&self) -> &mujoco_sys::mjData {
        self.raw()
    }
}

// State and inputs: what a task writes.
read_write!(Data, m => r;
    qpos / qpos_mut: f64 = nq * 1,
    qvel / qvel_mut: f64 = nv * 1,
    act / act_mut: f64 = na * 1,
    ctrl / ctrl_mut: f64 = nu * 1,
    qacc_warmstart / qacc_warmstart_mut: f64 = nv * 1,
    qfrc_applied / qfrc_applied_mut: f64 = nv * 1,
    xfrc_applied / xfrc_applied_mut: f64 = nbody * 6,
    mocap_pos / mocap_pos_mut: f64 = nmocap * 3,
    mocap_quat / mocap_quat_mut: f64 = nmocap * 4,
);

// Quantities MuJoCo computes.
read_only!(Data, m => r;
    qacc: f64 = nv * 1,
    act_dot: f64 = na * 1,
    sensordata: f64 = nsensordata * 1,
    xpos: f64 = nbody * 3,
    xquat: f64 = nbody * 4,
    xmat: f64 = nbody * 9,
    xipos: f64 = nbody * 3,
    ximat: f64 = nbody * 9,
    xanchor: f64 = njnt * 3,
    xaxis: f64 = njnt * 3,
    geom_xpos: f64 = ngeom * 3,
    geom_xmat: f64 = ngeom * 9,
    site_xpos: f64 = nsite * 3,
    site_xmat: f64 = nsite * 9,
    cam_xpos: f64 = ncam * 3,
    cam_xmat: f64 = ncam * 9,
    light_xpos: f64 = nlight * 3,
    light_xdir: f64 = nlight * 3,
    subtree_com: f64 = nbody * 3,
    subtree_linvel: f64 = nbody * 3,
    subtree_angmom: f64 = nbody * 3,
    cvel: f64 = nbody * 6,
    cacc: f64 = nbody * 6,
    cfrc_int: f64 = nbody * 6,
    cfrc_ext: f64 = nbody * 6,
    actuator_length: f64 = nu * 1,
    actuator_velocity: f64 = nu * 1,
    actuator_force: f64 = nu * 1,
    qfrc_actuator: f64 = nv * 1,
    qfrc_bias: f64 = nv * 1,
    qfrc_passive: f64 = nv * 1,
    qfrc_constraint: f64 = nv * 1,
    ten_length: f64 = ntendon * 1,
    ten_velocity: f64 = ntendon * 1,
);
