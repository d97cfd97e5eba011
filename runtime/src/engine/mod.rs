//! Inference engines behind [`crate::Policy`].
//!
//! * [`native`](compile): the graph compiled into a fixed list of steps over preallocated
//!   buffers with AVX-512, AVX2 or portable kernels ([`Program`], [`kernels::isa`]); no
//!   allocation per call. Used whenever the graph is made of the operators it covers (every
//!   d3rq export and the DrQ-v2-style reference models) and the CPU has AVX-512 or AVX2.
//! * [`tract`](TractEngine): tract-onnx's optimised plan, for any other graph tract can run.
//!   Allocates its intermediate tensors on each call.

pub mod buffers;
pub mod compile;
pub mod kernels;
pub mod program;
pub mod team;
#[cfg(test)]
pub(crate) mod test_values;

pub use program::Program;

use crate::contract::ElemType;
use std::panic::{catch_unwind, AssertUnwindSafe};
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

/// A test observation for a model's input: deterministic pseudo-random bytes, or floats in
/// [-1, 1), of `len` elements. Used to check one engine against another at load.
pub fn probe_observation(input_type: ElemType, len: usize) -> (Vec<u8>, Vec<f32>) {
    let mut seed = 0x9E37_79B9_7F4A_7C15u64;
    let mut next = || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        seed
    };
    match input_type {
        ElemType::U8 => ((0..len).map(|_| (next() >> 56) as u8).collect(), Vec::new()),
        ElemType::F32 => (
            Vec::new(),
            (0..len)
                .map(|_| (next() >> 40) as f32 / (1u64 << 23) as f32 - 1.0)
                .collect(),
        ),
    }
}

/// Whether two engines' outputs agree: equal, within 1e-4 (relative above 1), or both NaN.
pub fn outputs_agree(a: &[f32], b: &[f32]) -> bool {
    outputs_close(a, b, 1e-4)
}

/// Whether two outputs agree within `tol` (absolute, relative above 1), NaN with NaN.
pub fn outputs_close(a: &[f32], b: &[f32], tol: f32) -> bool {
    a.len() == b.len()
        && a.iter().zip(b).all(|(x, y)| {
            (x.is_nan() && y.is_nan()) || x == y || (x - y).abs() <= tol * y.abs().max(1.0)
        })
}

/// Runs a call into tract, turning a panic into an error. tract 0.23 panics on some malformed
/// graphs instead of returning an error (found by fuzzing: a missing key in its graph
/// parser; out-of-range indexing in the shape inference of Flatten, Conv padding and
/// MatMul), and a library must refuse bad input, not unwind into its caller (or abort
/// through the C ABI). Nothing tract built during the failed call is kept.
pub(crate) fn guard_tract<T>(what: &str, f: impl FnOnce() -> TractResult<T>) -> TractResult<T> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(result) => result,
        Err(payload) => {
            let msg = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "no message".to_string());
            Err(anyhow::anyhow!(
                "tract failed {what} ({msg}): the graph is malformed"
            ))
        }
    }
}

/// Refuses a typed model any of whose tensors exceeds [`crate::limits::MAX_TENSOR_ELEMENTS`]
/// (or has a shape tract could not make concrete from a fixed input), before the test run
/// would allocate it.
fn check_tensor_sizes(typed: &TypedModel) -> TractResult<()> {
    let limit = crate::limits::MAX_TENSOR_ELEMENTS;
    for node in typed.nodes() {
        for output in &node.outputs {
            let Some(shape) = output.fact.shape.as_concrete() else {
                continue;
            };
            if crate::limits::checked_numel(shape).is_none_or(|n| n > limit) {
                anyhow::bail!(
                    "node `{}` computes a tensor of shape {shape:?}, more than the runtime's limit of {limit} elements",
                    node.name
                );
            }
        }
    }
    Ok(())
}

/// A tract plan for the fixed input shape: optimised, unless tract's optimiser changed what
/// the graph computes.
#[derive(Debug, Clone)]
pub struct TractEngine {
    plan: Arc<TypedSimplePlan>,
    input_shape: Vec<usize>,
    input_type: ElemType,
    unoptimised: Option<String>,
}

impl TractEngine {
    /// Types and optimises `model` for one input of `input_shape`. The optimised plan is run
    /// once against the typed model as written on a [`probe_observation`]: tract's
    /// optimiser has been seen to change results (tract-onnx 0.23.10 fuses `k − Conv(x)`
    /// into the convolution as `Conv(x) + k`, and `k / Conv(x)` as ∞). Where they disagree
    /// the typed model runs instead (slower, as written) and [`TractEngine::unoptimised`]
    /// says why.
    pub fn new(
        model: InferenceModel,
        input_type: ElemType,
        input_shape: &[usize],
    ) -> TractResult<TractEngine> {
        guard_tract("typing and optimising the graph", || {
            Self::prepare(model, input_type, input_shape)
        })
    }

    fn prepare(
        model: InferenceModel,
        input_type: ElemType,
        input_shape: &[usize],
    ) -> TractResult<TractEngine> {
        let dt = match input_type {
            ElemType::U8 => u8::datum_type(),
            ElemType::F32 => f32::datum_type(),
        };
        let typed = model
            .with_input_fact(0, InferenceFact::dt_shape(dt, input_shape))?
            .into_typed()?;
        check_tensor_sizes(&typed)?;
        let optimised = SimplePlan::new(typed.clone().into_optimized()?)?;
        let as_written = SimplePlan::new(typed)?;
        let mut engine = TractEngine {
            plan: optimised,
            input_shape: input_shape.to_vec(),
            input_type,
            unoptimised: None,
        };
        let (bytes, floats) = probe_observation(input_type, input_shape.iter().product());
        let probe = match input_type {
            ElemType::U8 => Tensor::from_shape(input_shape, &bytes)?,
            ElemType::F32 => Tensor::from_shape(input_shape, &floats)?,
        };
        let (mut fast, mut reference) = (Vec::new(), Vec::new());
        engine.run(&mut engine.state()?, probe.clone(), &mut fast)?;
        engine.run(&mut SimpleState::new(&as_written)?, probe, &mut reference)?;
        if !outputs_agree(&fast, &reference) {
            engine.unoptimised = Some(format!(
                "tract's optimised plan disagrees with the graph as written on a test \
                 observation (optimised {:?}, as written {:?}): running it unoptimised",
                &fast[..fast.len().min(4)],
                &reference[..reference.len().min(4)]
            ));
            engine.plan = as_written;
        }
        Ok(engine)
    }

    /// Why the plan runs unoptimised, when it does.
    pub fn unoptimised(&self) -> Option<&str> {
        self.unoptimised.as_deref()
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
        let result = guard_tract("running the graph", || state.run(tvec!(input.into())))?;
        let t = result[0].cast_to::<f32>()?;
        out.clear();
        out.extend(t.to_plain_array_view::<f32>()?.iter().copied());
        Ok(())
    }
}
