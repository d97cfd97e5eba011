//! Fuzzing ONNX files through `Policy::load` (protobuf decoding, the contract checks, the
//! native compiler, tract) and `act` on what loads: every mutant must load or be refused
//! with an error, never panic, abort, hang or allocate what it merely declares. Mutants are
//! byte-level and structure-aware (the protobuf decoded, a dimension, attribute, operator,
//! edge or metadata value changed, encoded again). ≈ 30 s here; hours by hand with
//! `D3RQ_FUZZ_SECONDS` (see the fuzzkit crate).

mod common;

use common::onnx::{attr_int, f32_tensor, model, node, state_metadata, state_policy, value_info};
use fuzzkit::{Campaign, CappedAlloc, Mutator, Outcome};
use prost::Message;
use runtime::contract::{self, ObsKind, PolicyMetadata};
use runtime::onnx_proto::{attr_ints, i64_tensor};
use runtime::{ElemType, Policy};
use tract_onnx::pb;
use tract_onnx::pb::tensor_proto::DataType;

#[global_allocator]
static ALLOC: CappedAlloc = CappedAlloc::new(1 << 30);

/// A small pixel policy in the exporter's form: u8 frames, /255 − 0.5 in the graph, a strided
/// conv, trunk Linear + LayerNorm + Tanh, a head.
fn pixel_policy() -> pb::ModelProto {
    let (c, s, k) = (9usize, 12usize, 4usize);
    let side = (s - 3) / 2 + 1;
    let flat = k * side * side;
    let meta = PolicyMetadata {
        obs_kind: ObsKind::Pixels,
        obs_shape: vec![c, s, s],
        frame_stack: 3,
        ..state_metadata("cartpole_balance", 0, 1)
    };
    let w = |n: usize, scale: f32| (0..n).map(|i| ((i % 7) as f32 - 3.0) * scale).collect();
    model(
        vec![
            node("Cast", &["obs"], &["f"], vec![attr_int("to", 1)]),
            node("Div", &["f", "d"], &["g"], vec![]),
            node("Sub", &["g", "h"], &["x"], vec![]),
            node(
                "Conv",
                &["x", "cw", "cb"],
                &["c"],
                vec![attr_ints("strides", &[2, 2])],
            ),
            node("Relu", &["c"], &["r"], vec![]),
            node("Flatten", &["r"], &["fl"], vec![attr_int("axis", 1)]),
            node(
                "Gemm",
                &["fl", "tw", "tb"],
                &["t"],
                vec![attr_int("transB", 1)],
            ),
            node("LayerNormalization", &["t", "ls", "lb"], &["ln"], vec![]),
            node("Tanh", &["ln"], &["th"], vec![]),
            node(
                "Gemm",
                &["th", "aw", "ab"],
                &["pre"],
                vec![attr_int("transB", 1)],
            ),
            node("Tanh", &["pre"], &[contract::OUTPUT_NAME], vec![]),
        ],
        vec![
            f32_tensor("d", &[], vec![255.0]),
            f32_tensor("h", &[], vec![0.5]),
            f32_tensor("cw", &[k as i64, c as i64, 3, 3], w(k * c * 9, 0.01)),
            f32_tensor("cb", &[k as i64], vec![0.1; k]),
            f32_tensor("tw", &[6, flat as i64], w(6 * flat, 0.02)),
            f32_tensor("tb", &[6], vec![0.0; 6]),
            f32_tensor("ls", &[6], vec![1.0; 6]),
            f32_tensor("lb", &[6], vec![0.0; 6]),
            f32_tensor("aw", &[1, 6], w(6, 0.3)),
            f32_tensor("ab", &[1], vec![0.0]),
            i64_tensor("unused_shape", &[2], vec![1, -1]),
        ],
        value_info(
            contract::INPUT_NAME,
            DataType::Uint8,
            &[Some(1), Some(c as i64), Some(s as i64), Some(s as i64)],
        ),
        value_info(contract::OUTPUT_NAME, DataType::Float, &[Some(1), Some(1)]),
        Some(&meta),
    )
}

const OPS: [&str; 14] = [
    "Relu",
    "Tanh",
    "Gemm",
    "Conv",
    "MatMul",
    "Add",
    "Reshape",
    "Flatten",
    "MaxPool",
    "BatchNormalization",
    "Softmax",
    "Identity",
    "Loop",
    "NoSuchOp",
];

/// One change to the decoded model.
fn mutate_model(m: &mut Mutator, mp: &mut pb::ModelProto) {
    let Some(g) = mp.graph.as_mut() else { return };
    match m.below(9) {
        0 if !g.initializer.is_empty() => {
            let t = m.below(g.initializer.len());
            let t = &mut g.initializer[t];
            if t.dims.is_empty() || m.chance(0.2) {
                t.dims.push(m.interesting_int());
            } else {
                let d = m.below(t.dims.len());
                t.dims[d] = m.interesting_int();
            }
        }
        1 if !g.initializer.is_empty() => {
            let t = m.below(g.initializer.len());
            let t = &mut g.initializer[t];
            let keep = m.below(t.float_data.len() + 1);
            t.float_data.truncate(keep);
            if m.chance(0.3) {
                t.data_type = m.below(20) as i32;
            }
        }
        2 => {
            // The input's declared shape or element type.
            if let Some(pb::type_proto::Value::TensorType(tt)) = g
                .input
                .first_mut()
                .and_then(|i| i.r#type.as_mut())
                .and_then(|t| t.value.as_mut())
            {
                if m.chance(0.3) {
                    tt.elem_type = m.below(17) as i32;
                } else if let Some(shape) = tt.shape.as_mut() {
                    if !shape.dim.is_empty() {
                        let d = m.below(shape.dim.len());
                        shape.dim[d].value = Some(if m.chance(0.2) {
                            pb::tensor_shape_proto::dimension::Value::DimParam("N".into())
                        } else {
                            pb::tensor_shape_proto::dimension::Value::DimValue(m.interesting_int())
                        });
                    }
                }
            }
        }
        3 if !g.node.is_empty() => {
            let n = m.below(g.node.len());
            let node = &mut g.node[n];
            if node.attribute.is_empty() || m.chance(0.3) {
                let name = *m.pick(&[
                    "axis", "strides", "pads", "group", "transA", "to", "epsilon",
                ]);
                node.attribute
                    .push(attr_ints(name, &[m.interesting_int(), 1]));
            } else {
                let a = m.below(node.attribute.len());
                let attr = &mut node.attribute[a];
                attr.i = m.interesting_int();
                for v in attr.ints.iter_mut() {
                    if m.chance(0.5) {
                        *v = m.interesting_int();
                    }
                }
                attr.f = m.interesting_f64() as f32;
            }
        }
        4 if !g.node.is_empty() => {
            let n = m.below(g.node.len());
            g.node[n].op_type = m.pick(&OPS).to_string();
        }
        5 if !g.node.is_empty() => {
            // Rewire an edge: to another value, to the node's own output (a cycle), or nowhere.
            let names: Vec<String> = g.node.iter().flat_map(|n| n.output.clone()).collect();
            let n = m.below(g.node.len());
            let node = &mut g.node[n];
            if !node.input.is_empty() {
                let i = m.below(node.input.len());
                node.input[i] = match m.below(3) {
                    0 => m.pick(&names).clone(),
                    1 => node.output.first().cloned().unwrap_or_default(),
                    _ => "missing".to_string(),
                };
            }
        }
        6 if !g.node.is_empty() => {
            let n = m.below(g.node.len());
            if m.chance(0.5) {
                g.node.remove(n);
            } else {
                let copy = g.node[n].clone();
                g.node.insert(m.below(g.node.len() + 1), copy);
            }
        }
        7 if !mp.metadata_props.is_empty() => {
            let p = m.below(mp.metadata_props.len());
            let value = match m.below(4) {
                0 => format!("[{}]", m.interesting_int()),
                1 => format!("[9,{},84]", m.interesting_int()),
                2 => m.interesting_f64().to_string(),
                _ => String::new(),
            };
            mp.metadata_props[p].value = value;
        }
        _ => {
            mp.opset_import
                .iter_mut()
                .for_each(|o| o.version = m.interesting_int());
        }
    }
}

fn structured(m: &mut Mutator, input: &[u8]) -> Option<Vec<u8>> {
    let mut mp = pb::ModelProto::decode(input).ok()?;
    for _ in 0..1 + m.below(3) {
        mutate_model(m, &mut mp);
    }
    Some(mp.encode_to_vec())
}

fn load_and_act(path: &std::path::Path, bytes: &[u8]) -> Outcome {
    if let Err(e) = std::fs::write(path, bytes) {
        panic!("cannot write the fuzz input {}: {e}", path.display());
    }
    let mut policy = match Policy::load(path) {
        Ok(p) => p,
        // The scratch path is in every message: blanked, so refusals group by their reason.
        Err(e) => {
            let msg = e.to_string().replace(&path.display().to_string(), "FILE");
            return Outcome::Refused(msg);
        }
    };
    let info = policy.info().clone();
    let n = info.obs_len();
    let result = match info.input_type {
        ElemType::U8 => policy.act(&vec![128u8; n]).map(|a| a.len()),
        _ => policy.act(&vec![0.25f32; n]).map(|a| a.len()),
    };
    match result {
        Ok(len) if len == info.action_dim => {}
        Ok(len) => panic!(
            "act returned {len} values for an action of {}",
            info.action_dim
        ),
        Err(e) => return Outcome::Refused(format!("act: {e}")),
    }
    // A wrong-length observation is an error, never a read past the buffer.
    if policy.act(&vec![0u8; n + 1]).is_ok() || policy.act(&vec![0f32; n + 1]).is_ok() {
        panic!("an observation of {} values was accepted for {n}", n + 1);
    }
    Outcome::Accepted
}

#[test]
fn onnx_mutants_load_or_are_refused() {
    let meta = state_metadata("cartpole_swingup", 5, 1);
    let corpus = vec![
        state_policy(5, 1, 0.2, Some(&meta), 5).encode_to_vec(),
        pixel_policy().encode_to_vec(),
    ];
    let dir = common::onnx::scratch("fuzz-onnx");
    let path = dir.join("mutant.onnx");
    let report = Campaign::new("onnx", 30)
        .allocator(&ALLOC)
        .run(&corpus, Some(&structured), |b| load_and_act(&path, b));
    let _ = std::fs::remove_dir_all(&dir);
    report.assert_clean();
}
