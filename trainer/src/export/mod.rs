//! ONNX export of the acting policy (encoder + actor mean), written directly as ONNX protobuf
//! with `tract_onnx::pb` (prost) types under the runtime's contract
//! ([`runtime::contract`]: input `obs`, output `action`, opset 17, metadata properties).
//!
//! Pixel policies take `u8[1, 3·stack, H, W]` and normalise inside the graph
//! (`Cast → /255 → −0.5`); state policies take `f32[1, S]`. Both output `f32[1, A]` in
//! [-1, 1] (the actor's tanh mean). Every file is loaded back through the runtime and
//! compared with libtorch's forward before it is renamed into place.
//!
//! Rooms: [`graph`] (node list → model), [`layers`] (one function
//! per exported layer, with [`runtime::onnx_proto`]'s protobuf values), [`weights`] (tensor → initializer), [`policy_graph`] (the policy's
//! forward pass as a graph), [`check`] (runtime vs libtorch), [`write`] (staged, checked,
//! atomic write), [`from_run`] (checkpoint and run directory → policy and metadata),
//! [`versions`] (the policy versions the learner publishes to its actors).

pub mod check;
mod error;
pub mod from_run;
pub mod graph;
pub mod layers;
pub mod policy_graph;
pub mod versions;
pub mod weights;
pub mod write;

pub use check::{check_file, reference_actions, Agreement, Observations, MAX_CHECK_OBSERVATIONS};
pub use error::ExportError;
pub use from_run::{checkpoint_path, load_source, policy_metadata, ExportSource};
pub use policy_graph::policy_model;
pub use versions::PolicyVersions;
pub use write::{export_policy, export_policy_with, ExportOptions, ExportReport};
