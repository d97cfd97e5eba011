//! Reading a node's attributes and inputs.

use super::{unsupported, R};
use tract_onnx::pb;

pub(super) fn attr<'a>(n: &'a pb::NodeProto, name: &str) -> Option<&'a pb::AttributeProto> {
    n.attribute.iter().find(|a| a.name == name)
}
pub(super) fn attr_i(n: &pb::NodeProto, name: &str) -> Option<i64> {
    attr(n, name).map(|a| a.i)
}
pub(super) fn attr_f(n: &pb::NodeProto, name: &str) -> Option<f32> {
    attr(n, name).map(|a| a.f)
}
pub(super) fn attr_ints(n: &pb::NodeProto, name: &str) -> Option<Vec<i64>> {
    attr(n, name).map(|a| a.ints.clone())
}
pub(super) fn attr_s(n: &pb::NodeProto, name: &str) -> Option<String> {
    attr(n, name).map(|a| String::from_utf8_lossy(&a.s).into_owned())
}

/// Input `i` of the node, which must be given.
pub(super) fn input(n: &pb::NodeProto, i: usize) -> R<&str> {
    match n.input.get(i) {
        Some(s) if !s.is_empty() => Ok(s.as_str()),
        _ => unsupported(format!("missing input {i}")),
    }
}

/// Optional input `i` of the node (absent or the empty name: not given).
pub(super) fn optional_input(n: &pb::NodeProto, i: usize) -> Option<&str> {
    n.input.get(i).map(String::as_str).filter(|s| !s.is_empty())
}
