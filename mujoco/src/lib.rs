//! A safe Rust API over the MuJoCo 2.2 C library (Debian's `libmujoco-dev`).
//!
//! - [`Model`]: a compiled model from MJCF (file or string); errors carry MuJoCo's message.
//! - [`Data`]: simulation state, `reset` / `forward` / `step` / `step1` / `step2`, typed
//!   slices (`qpos`, `xmat`, `sensordata`, ...), warnings.
//! - [`Renderer`]: offscreen rendering into a caller's RGB buffer, on OSMesa or EGL (headless,
//!   on a GPU or Mesa's surfaceless platform), loaded at run time ([`gl`]).
//!
//! MuJoCo's fatal errors become [`Error::Mujoco`] instead of exiting the process, and
//! its warnings are collected (see [`take_warning_messages`]).
#![warn(missing_docs)]

mod arrays;
mod data;
mod error;
pub mod gl;
mod guard;
mod model;
mod model_edit;
mod names;
mod render;

pub use data::{Data, WarningCounts, WarningKind};
pub use error::{Error, Result};
pub use gl::{GlBackend, GlChoice};
pub use guard::take_warning_messages;
pub use model::{DisableFlag, Model};
pub use mujoco_sys as sys;
pub use names::ObjKind;
pub use render::{Camera, RenderOptions, Renderer, MAX_RENDER_SIDE};

/// The MuJoCo library version as a string, e.g. "2.2.2".
pub fn mujoco_version() -> String {
    // SAFETY: mj_version takes no arguments and returns an int.
    let v = unsafe { mujoco_sys::mj_version() };
    format!("{}.{}.{}", v / 100, (v / 10) % 10, v % 10)
}
