//! A growing ONNX graph: nodes in execution order and their constant inputs (initializers),
//! closed into a `ModelProto` under the runtime's contract (opset, IR version, names,
//! metadata properties).

use runtime::contract::{self, PolicyMetadata};
use runtime::onnx_proto;
use tract_onnx::pb;

/// Nodes and initializers added so far. Every node has one output, named like the node, so a
/// layer function returns the name of the value it produced.
#[derive(Debug, Default)]
pub struct GraphBuilder {
    nodes: Vec<pb::NodeProto>,
    initializers: Vec<pb::TensorProto>,
}

impl GraphBuilder {
    /// An empty graph.
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a constant (initializer) and returns its name.
    pub fn constant(&mut self, tensor: pb::TensorProto) -> String {
        let name = tensor.name.clone();
        self.initializers.push(tensor);
        name
    }

    /// Adds a node `op(inputs) -> output` with `attributes` and returns `output`.
    pub fn node(
        &mut self,
        op: &str,
        inputs: &[&str],
        output: &str,
        attributes: Vec<pb::AttributeProto>,
    ) -> String {
        self.nodes.push(pb::NodeProto {
            op_type: op.to_string(),
            name: output.to_string(),
            input: inputs.iter().map(|s| s.to_string()).collect(),
            output: vec![output.to_string()],
            attribute: attributes,
            ..Default::default()
        });
        output.to_string()
    }

    /// The model: this graph between `input` and `output` (the last node must produce
    /// `output`'s name), with `metadata` as its properties.
    pub fn into_model(
        self,
        input: pb::ValueInfoProto,
        output: pb::ValueInfoProto,
        metadata: &PolicyMetadata,
    ) -> pb::ModelProto {
        let mut model = onnx_proto::model(
            contract::OPSET,
            self.nodes,
            self.initializers,
            input,
            output,
        );
        model.producer_name = "d3rq-trainer".into();
        model.producer_version = contract::PROJECT_VERSION.into();
        model.doc_string = format!(
            "d3rq policy for {} ({} observations): encoder + actor mean, tanh-squashed",
            metadata.task, metadata.obs_kind
        );
        if let Some(graph) = model.graph.as_mut() {
            graph.name = "d3rq_policy".into();
        }
        model.metadata_props = metadata
            .to_properties()
            .into_iter()
            .map(|(key, value)| pb::StringStringEntryProto { key, value })
            .collect();
        model
    }
}
