//! Reading an ONNX file and checking it is a usable policy: decodes the protobuf, finds the
//! single input and output, reads their types and shapes, reads the d3rq metadata, and
//! names any operator the runtime cannot run.

use crate::contract::{self, ElemType, ObsKind, PolicyMetadata};
use crate::error::{Result, RuntimeError};
use prost::Message;
use std::path::{Path, PathBuf};
use tract_onnx::pb;
use tract_onnx::pb::tensor_proto::DataType;
use tract_onnx::pb::tensor_shape_proto::dimension::Value as Dim;
use tract_onnx::pb::type_proto::Value as TypeValue;

/// A decoded, checked ONNX policy file.
#[derive(Debug, Clone)]
pub struct ModelFile {
    /// Where it came from.
    pub path: PathBuf,
    /// The decoded protobuf.
    pub proto: pb::ModelProto,
    /// The graph input's name.
    pub input_name: String,
    /// The graph output's name.
    pub output_name: String,
    /// Element type of the input.
    pub input_type: ElemType,
    /// Input dimensions as declared: `None` for a symbolic (or absent) dimension.
    pub input_dims: Vec<Option<usize>>,
    /// Output dimensions as declared.
    pub output_dims: Vec<Option<usize>>,
    /// The d3rq metadata, when the file has some.
    pub metadata: Option<PolicyMetadata>,
    /// The default-domain operator set version.
    pub opset: i64,
}

impl ModelFile {
    /// Reads and checks `path`.
    pub fn read(path: &Path) -> Result<ModelFile> {
        let bytes = std::fs::read(path).map_err(|source| RuntimeError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_bytes(path, &bytes)
    }

    /// Checks `bytes`, naming `path` in errors.
    pub fn from_bytes(path: &Path, bytes: &[u8]) -> Result<ModelFile> {
        let not_onnx = |reason: String| RuntimeError::NotOnnx {
            path: path.to_path_buf(),
            reason,
        };
        let sig = |what: String| RuntimeError::BadSignature {
            path: path.to_path_buf(),
            what,
        };
        if bytes.is_empty() {
            return Err(not_onnx("the file is empty".into()));
        }
        let proto =
            pb::ModelProto::decode(bytes).map_err(|e| not_onnx(format!("protobuf: {e}")))?;
        // A valid ModelProto has an IR version, an opset import and a graph with at least one
        // node; a random file that happens to decode, or one cut at a field boundary, lacks one.
        if proto.ir_version <= 0 {
            return Err(not_onnx("no ir_version".into()));
        }
        let opset = proto
            .opset_import
            .iter()
            .find(|o| o.domain.is_empty() || o.domain == "ai.onnx")
            .map(|o| o.version)
            .ok_or_else(|| not_onnx("no default-domain opset_import".into()))?;
        let graph = proto
            .graph
            .as_ref()
            .ok_or_else(|| not_onnx("no graph".into()))?;
        if graph.node.is_empty() {
            return Err(not_onnx("the graph has no node".into()));
        }
        check_operators(path, graph)?;

        let initializers: std::collections::HashSet<&str> =
            graph.initializer.iter().map(|t| t.name.as_str()).collect();
        let inputs: Vec<&pb::ValueInfoProto> = graph
            .input
            .iter()
            .filter(|i| !initializers.contains(i.name.as_str()))
            .collect();
        let [input] = inputs.as_slice() else {
            return Err(sig(format!(
                "a policy has exactly one input, this graph has {}: {:?}",
                inputs.len(),
                inputs.iter().map(|i| &i.name).collect::<Vec<_>>()
            )));
        };
        let [output] = graph.output.as_slice() else {
            return Err(sig(format!(
                "a policy has exactly one output, this graph has {}: {:?}",
                graph.output.len(),
                graph.output.iter().map(|o| &o.name).collect::<Vec<_>>()
            )));
        };
        let (in_dt, input_dims) =
            tensor_type(input).map_err(|e| sig(format!("input `{}`: {e}", input.name)))?;
        let (out_dt, output_dims) =
            tensor_type(output).map_err(|e| sig(format!("output `{}`: {e}", output.name)))?;
        let input_type = match in_dt {
            DataType::Uint8 => ElemType::U8,
            DataType::Float => ElemType::F32,
            other => {
                return Err(sig(format!(
                    "input `{}` is {:?}; a policy input is uint8 (pixels) or float32 (state)",
                    input.name, other
                )))
            }
        };
        if out_dt != DataType::Float {
            return Err(sig(format!(
                "output `{}` is {:?}; a policy output is float32",
                output.name, out_dt
            )));
        }
        let metadata = PolicyMetadata::from_properties(
            proto
                .metadata_props
                .iter()
                .map(|p| (p.key.as_str(), p.value.as_str())),
        )
        .map_err(|source| RuntimeError::Metadata {
            path: path.to_path_buf(),
            source,
        })?;
        let file = ModelFile {
            path: path.to_path_buf(),
            input_name: input.name.clone(),
            output_name: output.name.clone(),
            input_type,
            input_dims,
            output_dims,
            metadata,
            opset,
            proto,
        };
        if let Some(meta) = &file.metadata {
            file.check_contract(meta)?;
        }
        Ok(file)
    }

    /// Checks a d3rq file's signature against its own metadata and the contract.
    fn check_contract(&self, meta: &PolicyMetadata) -> Result<()> {
        let sig = |what: String| RuntimeError::BadSignature {
            path: self.path.clone(),
            what,
        };
        if self.input_name != contract::INPUT_NAME || self.output_name != contract::OUTPUT_NAME {
            return Err(sig(format!(
                "d3rq policies name their input `{}` and output `{}`, this file has `{}` and `{}`",
                contract::INPUT_NAME,
                contract::OUTPUT_NAME,
                self.input_name,
                self.output_name
            )));
        }
        let want = meta.obs_kind.input_dtype();
        if self.input_type != want {
            return Err(sig(format!(
                "{} policies take {want} input, this file's input is {}",
                meta.obs_kind, self.input_type
            )));
        }
        check_dims("input", &self.input_dims, &meta.input_shape()).map_err(sig)?;
        check_dims("output", &self.output_dims, &meta.output_shape()).map_err(sig)?;
        Ok(())
    }
}

/// Checks declared `dims` against `want`: same rank, every fixed dimension equal, a symbolic
/// batch dimension allowed.
pub fn check_dims(what: &str, dims: &[Option<usize>], want: &[usize]) -> Result<(), String> {
    let matches = dims.len() == want.len()
        && dims
            .iter()
            .zip(want)
            .enumerate()
            .all(|(i, (d, w))| match d {
                Some(d) => d == w,
                None => i == 0,
            });
    if matches {
        Ok(())
    } else {
        Err(format!(
            "{what} shape is {} but the metadata says {want:?}",
            format_dims(dims)
        ))
    }
}

/// Formats dims like `[N, 9, 84, 84]` (`?` for a symbolic dimension).
pub fn format_dims(dims: &[Option<usize>]) -> String {
    let items: Vec<String> = dims
        .iter()
        .map(|d| d.map_or_else(|| "?".to_string(), |d| d.to_string()))
        .collect();
    format!("[{}]", items.join(", "))
}

fn tensor_type(v: &pb::ValueInfoProto) -> Result<(DataType, Vec<Option<usize>>), String> {
    let Some(TypeValue::TensorType(t)) = v.r#type.as_ref().and_then(|t| t.value.as_ref()) else {
        return Err("has no tensor type".into());
    };
    let dt = DataType::try_from(t.elem_type)
        .map_err(|_| format!("unknown element type {}", t.elem_type))?;
    let shape = t.shape.as_ref().ok_or("has no declared shape")?;
    let dims = shape
        .dim
        .iter()
        .map(|d| match d.value {
            Some(Dim::DimValue(v)) if v > 0 => Ok(Some(v as usize)),
            Some(Dim::DimValue(v)) => Err(format!("has dimension {v}")),
            Some(Dim::DimParam(_)) | None => Ok(None),
        })
        .collect::<Result<Vec<_>, String>>()?;
    Ok((dt, dims))
}

/// Refuses the first node whose operator tract-onnx does not implement, naming it.
fn check_operators(path: &Path, graph: &pb::GraphProto) -> Result<()> {
    let known = &tract_onnx::onnx().op_register.0;
    for node in &graph.node {
        let default_domain = node.domain.is_empty() || node.domain == "ai.onnx";
        // tract registers a few contrib operators (com.microsoft) under their bare names.
        if !known.contains_key(&node.op_type) || !(default_domain || node.domain == "com.microsoft")
        {
            let op = if default_domain {
                node.op_type.clone()
            } else {
                format!("{}::{}", node.domain, node.op_type)
            };
            return Err(RuntimeError::UnsupportedOperator {
                path: path.to_path_buf(),
                op,
                node: node.name.clone(),
            });
        }
    }
    Ok(())
}

/// Guesses the observation kind of a foreign model from its input: rank 4 means stacked
/// frames, rank 2 a state vector.
pub fn guess_obs_kind(dims: &[Option<usize>]) -> Option<ObsKind> {
    match dims.len() {
        4 => Some(ObsKind::Pixels),
        2 => Some(ObsKind::State),
        _ => None,
    }
}
