//! Inference engines behind [`crate::Policy`].
//!
//! * [`native`](compile): the graph compiled into a fixed list of steps over preallocated
//!   buffers with AVX-512 kernels ([`Program`]); no allocation per call. Used whenever the
//!   graph is made of the operators it covers (every d3rq export and the DrQ-v2-style
//!   reference models).
//! * [`tract`](TractEngine): tract-onnx's optimised plan, for any other graph tract can run.
//!   Allocates its intermediate tensors on each call.

pub mod buffers;
pub mod compile;
pub mod kernels;
pub mod program;

pub use program::Program;

use crate::contract::ElemType;
use std::sync::Arc;
use tract_onnx::prelude::*;
use tract_onnx::tract_core::plan::{SimplePlan, SimpleState};

/// Which engine runs a policy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum EngineKind {
    /// d3rq's compiled program (zero allocation per call).
    Native,
    /// tract-onnx's optimised plan.
    Tract,
}

impl std::fmt::Display for EngineKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            EngineKind::Native => "native",
            EngineKind::Tract => "tract",
        })
    }
}

/// A tract plan optimised for the fixed input shape.
#[derive(Debug, Clone)]
pub struct TractEngine {
    plan: Arc<TypedSimplePlan>,
    input_shape: Vec<usize>,
    input_type: ElemType,
}

impl TractEngine {
    /// Types and optimises `model` for one input of `input_shape`.
    pub fn new(
        model: InferenceModel,
        input_type: ElemType,
        input_shape: &[usize],
    ) -> TractResult<TractEngine> {
        let dt = match input_type {
            ElemType::U8 => u8::datum_type(),
            ElemType::F32 => f32::datum_type(),
        };
        let model = model
            .with_input_fact(0, InferenceFact::dt_shape(dt, input_shape))?
            .into_typed()?
            .into_optimized()?;
        let plan = SimplePlan::new(model)?;
        Ok(TractEngine {
            plan,
            input_shape: input_shape.to_vec(),
            input_type,
        })
    }

    /// A fresh state for one thread.
    pub fn state(&self) -> TractResult<TypedSimpleState> {
        SimpleState::new(&self.plan)
    }

    /// The optimised model (for per-node profiles).
    pub fn plan(&self) -> &Arc<TypedSimplePlan> {
        &self.plan
    }

    /// Builds the input tensor from bytes or floats.
    pub fn input_tensor(
        &self,
        bytes: Option<&[u8]>,
        floats: Option<&[f32]>,
    ) -> TractResult<Tensor> {
        let shape = &self.input_shape;
        Ok(match (self.input_type, bytes, floats) {
            (ElemType::U8, Some(b), _) => Tensor::from_shape(shape, b)?,
            (ElemType::F32, _, Some(f)) => Tensor::from_shape(shape, f)?,
            (ElemType::F32, Some(b), None) => {
                let f: Vec<f32> = b.iter().map(|&x| f32::from(x)).collect();
                Tensor::from_shape(shape, &f)?
            }
            _ => anyhow::bail!("no input of the model's type"),
        })
    }

    /// Runs one observation and copies the output into `out`.
    pub fn run(
        &self,
        state: &mut TypedSimpleState,
        input: Tensor,
        out: &mut Vec<f32>,
    ) -> TractResult<()> {
        let result = state.run(tvec!(input.into()))?;
        let t = result[0].cast_to::<f32>()?;
        out.clear();
        out.extend(t.to_plain_array_view::<f32>()?.iter().copied());
        Ok(())
    }
}
