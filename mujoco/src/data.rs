//! [`Data`]: the simulation state of one model (`mjData`) and the calls that advance it.

use std::ptr::NonNull;
use std::sync::Arc;

use mujoco_sys as sys;

use crate::error::{Error, Result};
use crate::guard;
use crate::model::Model;

/// The simulation state for a model, with the calls that step it.
///
/// `Data` holds its model in an `Arc`: many `Data` may share one read-only model, and
/// a `Data` that owns the only reference may edit it ([`Data::model_mut`]).
pub struct Data {
    raw: NonNull<sys::mjData>,
    model: Arc<Model>,
}

// SAFETY: mjData is a block of memory owned by this value, used only through
// `&mut self` for mutation; MuJoCo keeps no thread-local state tied to it.
unsafe impl Send for Data {}

impl Drop for Data {
    fn drop(&mut self) {
        // SAFETY: raw came from mj_makeData/mj_copyData and is freed once.
        unsafe { sys::mj_deleteData(self.raw.as_ptr()) }
    }
}

impl std::fmt::Debug for Data {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Data")
            .field("time", &self.time())
            .field("ncon", &self.ncon())
            .finish()
    }
}

/// One kind of MuJoCo simulation warning, as counted in `mjData::warning`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum WarningKind {
    /// (Near) singular inertia matrix.
    Inertia,
    /// Too many contacts for the contact buffer.
    ContactFull,
    /// Too many constraints.
    ConstraintFull,
    /// Too many visual geoms for the scene.
    VisualGeomFull,
    /// A bad number (NaN, inf, huge) in qpos.
    BadQpos,
    /// A bad number in qvel.
    BadQvel,
    /// A bad number in qacc: the simulation is unstable.
    BadQacc,
    /// A bad number in ctrl.
    BadCtrl,
}

impl WarningKind {
    /// All kinds, in `mjtWarning` order.
    pub const ALL: [WarningKind; 8] = [
        WarningKind::Inertia,
        WarningKind::ContactFull,
        WarningKind::ConstraintFull,
        WarningKind::VisualGeomFull,
        WarningKind::BadQpos,
        WarningKind::BadQvel,
        WarningKind::BadQacc,
        WarningKind::BadCtrl,
    ];
}

/// How often each warning fired since the last reset, with the last one's extra info
/// (usually the offending dof index).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct WarningCounts {
    /// Counts in [`WarningKind::ALL`] order.
    pub number: [i32; 8],
    /// `lastinfo` in the same order.
    pub last_info: [i32; 8],
}

impl WarningCounts {
    /// The kinds whose count is higher than in `before`.
    pub fn new_since(&self, before: &WarningCounts) -> Vec<WarningKind> {
        WarningKind::ALL
            .iter()
            .enumerate()
            .filter(|(i, _)| self.number[*i] > before.number[*i])
            .map(|(_, k)| *k)
            .collect()
    }

    /// Whether any warning has fired.
    pub fn any(&self) -> bool {
        self.number.iter().any(|&n| n > 0)
    }
}

impl Data {
    /// Allocates the state for `model`, at the model's reference configuration.
    pub fn new(model: Arc<Model>) -> Result<Data> {
        guard::install();
        let mut out: *mut sys::mjData = std::ptr::null_mut();
        // SAFETY: model is valid; out receives a new mjData.
        let rc = unsafe { sys::mjguard_make_data(model.as_ptr(), &mut out) };
        guard::check(rc, "mj_makeData")?;
        let raw = NonNull::new(out).ok_or(Error::Mujoco {
            call: "mj_makeData",
            message: "returned NULL".into(),
        })?;
        Ok(Data { raw, model })
    }

    /// The model this state belongs to.
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// The model, for editing; fails if other `Data` share it.
    pub fn model_mut(&mut self) -> Result<&mut Model> {
        Arc::get_mut(&mut self.model).ok_or(Error::ModelShared)
    }

    /// The raw `mjData`.
    pub fn raw(&self) -> &sys::mjData {
        // SAFETY: raw is valid for the lifetime of self.
        unsafe { self.raw.as_ref() }
    }

    /// The raw `mjData`, mutable.
    ///
    /// # Safety
    /// The caller must not replace MuJoCo's arrays or sizes.
    pub unsafe fn raw_mut(&mut self) -> &mut sys::mjData {
        // SAFETY: uniquely borrowed through &mut self.
        unsafe { self.raw.as_mut() }
    }

    pub(crate) fn as_mut_ptr(&mut self) -> *mut sys::mjData {
        self.raw.as_ptr()
    }

    fn call(
        &mut self,
        f: unsafe extern "C" fn(*const sys::mjModel, *mut sys::mjData) -> i32,
        name: &'static str,
    ) -> Result<()> {
        // SAFETY: model and data are valid and belong together (Data::new made this data for this model).
        let rc = unsafe { f(self.model.as_ptr(), self.raw.as_ptr()) };
        guard::check(rc, name)
    }

    /// `mj_resetData`: back to the model's reference state (qpos0, zero velocity, time 0).
    pub fn reset(&mut self) -> Result<()> {
        self.call(sys::mjguard_reset_data, "mj_resetData")
    }

    /// `mj_forward`: computes everything that depends on the state, without integrating.
    pub fn forward(&mut self) -> Result<()> {
        self.call(sys::mjguard_forward, "mj_forward")
    }

    /// `mj_step`: one physics step.
    pub fn step(&mut self) -> Result<()> {
        self.call(sys::mjguard_step, "mj_step")
    }

    /// `mj_step1`: the position- and velocity-dependent half of a step.
    pub fn step1(&mut self) -> Result<()> {
        self.call(sys::mjguard_step1, "mj_step1")
    }

    /// `mj_step2`: the rest of a step after [`Data::step1`] (forces, acceleration, integration).
    pub fn step2(&mut self) -> Result<()> {
        self.call(sys::mjguard_step2, "mj_step2")
    }

    /// Simulation time in seconds.
    pub fn time(&self) -> f64 {
        self.raw().time
    }

    /// Sets the simulation time.
    pub fn set_time(&mut self, t: f64) {
        // SAFETY: a plain field write.
        unsafe { self.raw_mut().time = t }
    }

    /// Number of active contacts.
    pub fn ncon(&self) -> usize {
        self.raw().ncon.max(0) as usize
    }

    /// The warning counters since the last reset.
    pub fn warning_counts(&self) -> WarningCounts {
        let mut c = WarningCounts::default();
        for (i, w) in self.raw().warning.iter().take(8).enumerate() {
            c.number[i] = w.number;
            c.last_info[i] = w.lastinfo;
        }
        c
    }

    /// Copies `values` into `ctrl`, checking the length.
    pub fn set_ctrl(&mut self, values: &[f64]) -> Result<()> {
        copy_into(self.ctrl_mut(), values, "ctrl")
    }

    /// Copies `values` into `qpos`, checking the length.
    pub fn set_qpos(&mut self, values: &[f64]) -> Result<()> {
        copy_into(self.qpos_mut(), values, "qpos")
    }

    /// Copies `values` into `qvel`, checking the length.
    pub fn set_qvel(&mut self, values: &[f64]) -> Result<()> {
        copy_into(self.qvel_mut(), values, "qvel")
    }

    /// A deep copy of this state (`mj_copyData`), sharing the same model.
    pub fn try_clone(&self) -> Result<Data> {
        let mut out: *mut sys::mjData = std::ptr::null_mut();
        // SAFETY: model and data are valid and belong together.
        let rc =
            unsafe { sys::mjguard_copy_data(self.model.as_ptr(), self.raw.as_ptr(), &mut out) };
        guard::check(rc, "mj_copyData")?;
        let raw = NonNull::new(out).ok_or(Error::Mujoco {
            call: "mj_copyData",
            message: "returned NULL".into(),
        })?;
        Ok(Data {
            raw,
            model: self.model.clone(),
        })
    }
}

fn copy_into(dst: &mut [f64], src: &[f64], what: &'static str) -> Result<()> {
    if dst.len() != src.len() {
        return Err(Error::BadLength {
            what,
            got: src.len(),
            expected: dst.len(),
        });
    }
    dst.copy_from_slice(src);
    Ok(())
}
