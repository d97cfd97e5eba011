//! The policy as an ONNX model: `obs` → (pixels: normalisation, encoder) → actor trunk →
//! policy MLP → `action`, under the runtime's contract.

use runtime::contract::{self, ObsKind, PolicyMetadata};
use tract_onnx::pb;
use tract_onnx::pb::tensor_proto::DataType;

use super::error::ExportError;
use super::graph::GraphBuilder;
use super::layers::{conv_relu, flatten, layer_norm, linear, normalize_pixels, relu, tanh, Value};
use crate::agent::Policy;
use crate::nets::{Actor, Encoder};
use runtime::onnx_proto::value_info;

/// Builds the ONNX model of `policy` (encoder, when it has one, then the actor's mean) with
/// `metadata` as its properties. The metadata must agree with the network.
pub fn policy_model(
    policy: &Policy,
    metadata: &PolicyMetadata,
) -> Result<pb::ModelProto, ExportError> {
    metadata.validate()?;
    check_against_network(policy, metadata)?;
    let shape = metadata.input_shape();
    let obs = Value::new(
        contract::INPUT_NAME,
        shape.iter().map(|&d| d as i64).collect(),
    );
    let mut g = GraphBuilder::new();
    let h = match &policy.encoder {
        Some(encoder) => encode(&mut g, &obs, encoder)?,
        None => obs.clone(),
    };
    if h.dims != [1, policy.repr_dim()] {
        return Err(ExportError::Graph(format!(
            "the encoder output is {:?} but the actor takes [1, {}]",
            h.dims,
            policy.repr_dim()
        )));
    }
    let action = act(&mut g, &h, &policy.actor)?;
    let want: Vec<i64> = metadata.output_shape().iter().map(|&d| d as i64).collect();
    if action.dims != want {
        return Err(ExportError::Graph(format!(
            "the actor outputs {:?} but the metadata declares {want:?}",
            action.dims
        )));
    }
    let elem = match metadata.obs_kind {
        ObsKind::Pixels => DataType::Uint8,
        ObsKind::State => DataType::Float,
    };
    Ok(g.into_model(
        value_info(contract::INPUT_NAME, elem, &shape),
        value_info(
            contract::OUTPUT_NAME,
            DataType::Float,
            &metadata.output_shape(),
        ),
        metadata,
    ))
}

/// Pixels: `/255 − 0.5`, four Conv+ReLU, flatten (the encoder's forward). Layers are named as
/// the checkpoint names their tensors (PyTorch `nn.Sequential` indices), so an error about
/// `actor.policy.2.weight` points at the same tensor in both.
fn encode(g: &mut GraphBuilder, obs: &Value, encoder: &Encoder) -> Result<Value, ExportError> {
    let mut x = normalize_pixels(g, obs, "encoder.normalized");
    for (i, conv) in encoder.convs().iter().enumerate() {
        x = conv_relu(g, &x, &format!("encoder.convnet.{}", 2 * i), conv)?;
    }
    Ok(flatten(g, &x, "encoder.flat"))
}

/// The actor's mean: trunk Linear → LayerNorm → Tanh, then Linear ReLU Linear ReLU Linear
/// Tanh, the last producing the contract's output.
fn act(g: &mut GraphBuilder, h: &Value, actor: &Actor) -> Result<Value, ExportError> {
    let x = linear(g, h, "actor.trunk.0", &actor.trunk)?;
    let x = layer_norm(g, &x, "actor.trunk.1", &actor.norm)?;
    let x = tanh(g, &x, "actor.trunk.2");
    let [l0, l2, l4] = &actor.policy;
    let x = linear(g, &x, "actor.policy.0", l0)?;
    let x = relu(g, &x, "actor.policy.1");
    let x = linear(g, &x, "actor.policy.2", l2)?;
    let x = relu(g, &x, "actor.policy.3");
    let x = linear(g, &x, "actor.policy.4", l4)?;
    Ok(tanh(g, &x, contract::OUTPUT_NAME))
}

/// The metadata describes the observations and actions this network was built for.
fn check_against_network(policy: &Policy, meta: &PolicyMetadata) -> Result<(), ExportError> {
    let spec = policy.spec();
    let (kind, shape, _) = spec.obs.contract_form();
    if meta.obs_kind != kind || meta.obs_shape != shape {
        return Err(ExportError::MetadataMismatch(format!(
            "the metadata says {} observations of shape {:?}, the network takes {kind} {shape:?}",
            meta.obs_kind, meta.obs_shape
        )));
    }
    if meta.action_dim() as i64 != spec.action_dim {
        return Err(ExportError::MetadataMismatch(format!(
            "the metadata has {} action bounds, the network outputs {} actions",
            meta.action_dim(),
            spec.action_dim
        )));
    }
    Ok(())
}
