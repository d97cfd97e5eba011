//! [`Physics`]: one task's model and simulation state, with dm_control's reset and step
//! semantics (`Physics.reset`, `after_reset`, the legacy `step`, `check_invalid_state`).

use std::sync::Arc;

use mujoco::{Data, DisableFlag, Model, WarningCounts};

use crate::error::{Error, Result};

/// A model (owned by this physics, so tasks may edit it) and its simulation state.
pub struct Physics {
    data: Data,
}

impl Physics {
    /// Takes ownership of a model and allocates its state.
    pub fn new(model: Model) -> Result<Physics> {
        Ok(Physics {
            data: Data::new(Arc::new(model))?,
        })
    }

    /// The model.
    pub fn model(&self) -> &Model {
        self.data.model()
    }

    /// The model, for the edits tasks make at reset. Fails only if a clone of this
    /// physics' `Data` (sharing the model) is alive.
    pub fn model_mut(&mut self) -> Result<&mut Model> {
        Ok(self.data.model_mut()?)
    }

    /// The simulation state.
    pub fn data(&self) -> &Data {
        &self.data
    }

    /// The simulation state, mutable.
    pub fn data_mut(&mut self) -> &mut Data {
        &mut self.data
    }

    /// `mj_forward` with actuation disabled, as dm_control runs it around resets (so
    /// acceleration-stage sensors see no actuator force).
    pub fn forward_without_actuation(&mut self) -> Result<()> {
        let was = self.model().is_disabled(DisableFlag::Actuation);
        self.model_mut()?.set_disabled(DisableFlag::Actuation, true);
        let result = self.data.forward();
        self.model_mut()?.set_disabled(DisableFlag::Actuation, was);
        Ok(result?)
    }

    /// dm_control's `Physics.reset`: `mj_resetData`, then a forward pass without actuation.
    pub fn reset(&mut self) -> Result<()> {
        self.data.reset()?;
        self.forward_without_actuation()
    }

    /// dm_control's `Physics.after_reset`: a forward pass without actuation.
    pub fn after_reset(&mut self) -> Result<()> {
        self.forward_without_actuation()
    }

    /// dm_control's legacy `Physics.step(n)`: for Euler models `mj_step2`, then
    /// `mj_step` × (n−1), then `mj_step1`; for RK4 models `mj_step` × n, then `mj_step1`.
    /// So positions and velocities are up to date on return, and acceleration-stage
    /// sensors hold the values of the last substep. New MuJoCo warnings make it an
    /// [`Error::Physics`] (dm_control's `PhysicsError`).
    pub fn step(&mut self, n: usize) -> Result<()> {
        let before = self.data.warning_counts();
        if self.model().is_rk4() {
            for _ in 0..n {
                self.data.step()?;
            }
        } else {
            self.data.step2()?;
            for _ in 1..n {
                self.data.step()?;
            }
        }
        self.data.step1()?;
        self.check_warnings(&before)
    }

    /// An [`Error::Physics`] if warnings were raised since `before`.
    pub fn check_warnings(&self, before: &WarningCounts) -> Result<()> {
        let new = self.data.warning_counts().new_since(before);
        if new.is_empty() {
            return Ok(());
        }
        let names: Vec<String> = new.iter().map(|k| format!("{k:?}")).collect();
        Err(Error::Physics {
            warnings: names.join(", "),
            time: self.data.time(),
        })
    }

    /// Writes `action` into `ctrl` unclipped, as dm_control does (MuJoCo clamps to
    /// `ctrlrange` internally). The caller checks the length.
    pub fn set_control(&mut self, action: &[f64]) {
        self.data.ctrl_mut().copy_from_slice(action);
    }

    /// Row-major 3×3 orientation of body `id` (`xmat`).
    pub fn body_xmat(&self, id: usize) -> &[f64] {
        &self.data.xmat()[id * 9..id * 9 + 9]
    }

    /// World position of body `id`'s frame (`xpos`).
    pub fn body_xpos(&self, id: usize) -> &[f64] {
        &self.data.xpos()[id * 3..id * 3 + 3]
    }

    /// World position of site `id`.
    pub fn site_xpos(&self, id: usize) -> &[f64] {
        &self.data.site_xpos()[id * 3..id * 3 + 3]
    }

    /// World position of geom `id`.
    pub fn geom_xpos(&self, id: usize) -> &[f64] {
        &self.data.geom_xpos()[id * 3..id * 3 + 3]
    }

    /// The values of sensor `id` in `sensordata`.
    pub fn sensor(&self, id: usize) -> &[f64] {
        let m = self.model();
        let adr = m.sensor_adr()[id] as usize;
        let dim = m.sensor_dim()[id] as usize;
        &self.data.sensordata()[adr..adr + dim]
    }

    /// qpos of the 1-dof joint `id`.
    pub fn joint_qpos(&self, id: usize) -> f64 {
        self.data.qpos()[self.model().jnt_qposadr()[id] as usize]
    }

    /// qvel of the 1-dof joint `id`.
    pub fn joint_qvel(&self, id: usize) -> f64 {
        self.data.qvel()[self.model().jnt_dofadr()[id] as usize]
    }

    /// Sets qpos of the 1-dof joint `id`.
    pub fn set_joint_qpos(&mut self, id: usize, value: f64) {
        let adr = self.model().jnt_qposadr()[id] as usize;
        self.data.qpos_mut()[adr] = value;
    }

    /// Number of active contacts.
    pub fn ncon(&self) -> usize {
        self.data.ncon()
    }
}
