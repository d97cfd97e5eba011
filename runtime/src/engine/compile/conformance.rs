//! ONNX's own backend node tests (`onnx/backend/test/data/node/*`, shipped in the `onnx`
//! wheel; `./scripts/setup` puts them in `.onnx-tests`) run on the native engine and on
//! tract, for every case of every operator the native engine claims.
//!
//! A case is one ONNX model and its recorded inputs and outputs. Its first input is the
//! observation; the others become constants (what a policy's weights are). Per engine a case
//! passes (matches the recorded output to rtol 1e-3, atol 1e-5), is declined (the engine
//! cannot compile it; a policy holding it would fall back), or fails (a wrong answer or a
//! panic: a bug). Cases whose input or output is not one float32 (or uint8) tensor are not
//! applicable to a policy runtime and are counted apart. The table goes to stderr and to
//! `target/onnx-conformance.md`; `docs/experiments/onnx-conformance.md` holds a copy.
//!
//! Run: `cargo test --release -p runtime --lib conformance -- --nocapture`.

use super::{compile, native_operators};
use crate::contract::ElemType;
use crate::engine::program::InputSlot;
use crate::engine::TractEngine;
use prost::Message;
use std::collections::BTreeMap;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use tract_onnx::pb;
use tract_onnx::prelude::*;

/// Ops the written-out LayerNorm cases may use besides the registered ones.
const LAYER_NORM_PATTERN_OPS: [&str; 3] = ["ReduceMean", "Pow", "Sqrt"];

fn node_tests_dir() -> PathBuf {
    if let Some(d) = std::env::var_os("D3RQ_ONNX_NODE_TESTS") {
        return PathBuf::from(d);
    }
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../.onnx-tests/onnx/backend/test/data/node")
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Outcome {
    Passed,
    Declined,
    Failed,
}

#[derive(Default)]
struct Row {
    native: [usize; 3],
    tract: [usize; 3],
    not_applicable: usize,
    failures: Vec<String>,
    declined_because: Vec<String>,
    not_applicable_because: Vec<String>,
}

/// A recorded tensor: shape, type, values as floats and (uint8 only) as bytes.
struct Data {
    dims: Vec<usize>,
    ty: ElemType,
    floats: Vec<f32>,
    bytes: Vec<u8>,
}

fn tensor_values(t: &pb::TensorProto) -> Result<Data, String> {
    use pb::tensor_proto::DataType as D;
    let ty = match D::try_from(t.data_type) {
        Ok(D::Float) => ElemType::F32,
        Ok(D::Uint8) => ElemType::U8,
        other => return Err(format!("a {other:?} tensor")),
    };
    let resolver = tract_onnx::data_resolver::MmapDataResolver;
    let tensor = tract_onnx::tensor::load_tensor(&resolver, t, None).map_err(|e| e.to_string())?;
    let dims = tensor.shape().to_vec();
    let floats = tensor
        .cast_to::<f32>()
        .map_err(|e| e.to_string())?
        .to_plain_array_view::<f32>()
        .map_err(|e| e.to_string())?
        .iter()
        .copied()
        .collect();
    let bytes = if ty == ElemType::U8 {
        tensor
            .to_plain_array_view::<u8>()
            .map_err(|e| e.to_string())?
            .iter()
            .copied()
            .collect()
    } else {
        Vec::new()
    };
    Ok(Data {
        dims,
        ty,
        floats,
        bytes,
    })
}

fn read_tensor(path: &Path) -> Result<pb::TensorProto, String> {
    let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
    pb::TensorProto::decode(bytes.as_slice()).map_err(|e| format!("{}: {e}", path.display()))
}

/// The operator a case exercises, if the native engine claims it.
fn claimed_operator(graph: &pb::GraphProto, case: &str) -> Option<String> {
    let registered: Vec<&str> = native_operators().collect();
    match graph.node.as_slice() {
        [n] if registered.contains(&n.op_type.as_str()) => Some(n.op_type.clone()),
        nodes
            if case.starts_with("test_layer_normalization")
                && nodes.iter().all(|n| {
                    registered.contains(&n.op_type.as_str())
                        || LAYER_NORM_PATTERN_OPS.contains(&n.op_type.as_str())
                }) =>
        {
            Some("LayerNormalization (written out)".into())
        }
        _ => None,
    }
}

fn close(got: &[f32], want: &[f32]) -> Result<(), String> {
    if got.len() != want.len() {
        return Err(format!("{} values, expected {}", got.len(), want.len()));
    }
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        let ok = (g.is_nan() && w.is_nan()) || g == w || (g - w).abs() <= 1e-5 + 1e-3 * w.abs();
        if !ok {
            return Err(format!("element {i}: {g}, expected {w}"));
        }
    }
    Ok(())
}

struct Prepared {
    model: pb::ModelProto,
    input_name: String,
    output_name: String,
    dims: Vec<usize>,
    ty: ElemType,
    floats: Vec<f32>,
    bytes: Vec<u8>,
    expected: Vec<f32>,
}

/// The case's model with every input but the first turned into a constant, and its data.
fn prepare(model: &pb::ModelProto, set: &Path) -> Result<Prepared, String> {
    let mut model = model.clone();
    let graph = model.graph.as_mut().ok_or("no graph")?;
    let init: Vec<String> = graph.initializer.iter().map(|t| t.name.clone()).collect();
    let inputs: Vec<String> = graph
        .input
        .iter()
        .map(|i| i.name.clone())
        .filter(|n| !init.contains(n))
        .collect();
    if graph.output.is_empty() || inputs.is_empty() {
        return Err(format!(
            "{} inputs, {} outputs",
            inputs.len(),
            graph.output.len()
        ));
    }
    // A policy reads one output: the others (LayerNormalization's mean, MaxPool's indices)
    // are dropped, as an exporter that does not use them leaves them out.
    graph.output.truncate(1);
    let mut first = None;
    for (i, name) in inputs.iter().enumerate() {
        let mut t = read_tensor(&set.join(format!("input_{i}.pb")))?;
        if i == 0 {
            first = Some(tensor_values(&t)?);
        } else {
            t.name = name.clone();
            graph.initializer.push(t);
        }
    }
    graph.input.retain(|i| i.name == inputs[0]);
    let Data {
        dims,
        ty,
        floats,
        bytes,
    } = first.ok_or("no input")?;
    let output = tensor_values(&read_tensor(&set.join("output_0.pb"))?)?;
    if output.ty != ElemType::F32 {
        return Err("a uint8 output".into());
    }
    Ok(Prepared {
        input_name: inputs[0].clone(),
        output_name: graph.output[0].name.clone(),
        model,
        dims,
        ty,
        floats,
        bytes,
        expected: output.floats,
    })
}

fn run_native(p: &Prepared) -> (Outcome, String) {
    let result = catch_unwind(AssertUnwindSafe(|| {
        let graph = p.model.graph.as_ref().expect("prepared with a graph");
        let program = match compile(
            graph,
            None,
            &p.input_name,
            p.ty == ElemType::U8,
            &p.dims,
            &p.output_name,
        ) {
            Ok(program) => program,
            Err(why) => return (Outcome::Declined, why.0),
        };
        let mut bufs = program.buffers();
        if let InputSlot::F32(slot) = program.input {
            bufs.get_mut(slot)[..p.floats.len()].copy_from_slice(&p.floats);
        }
        let out = program.run(&mut bufs, &p.bytes).to_vec();
        match close(&out, &p.expected) {
            Ok(()) => (Outcome::Passed, String::new()),
            Err(e) => (Outcome::Failed, e),
        }
    }));
    result.unwrap_or_else(|_| (Outcome::Failed, "panicked".into()))
}

fn run_tract(p: &Prepared) -> (Outcome, String) {
    let result = catch_unwind(AssertUnwindSafe(|| {
        let engine = match tract_onnx::onnx()
            .model_for_proto_model(&p.model)
            .and_then(|m| TractEngine::new(m, p.ty, &p.dims))
        {
            Ok(e) => e,
            Err(e) => return (Outcome::Declined, format!("{e:#}")),
        };
        let mut out = Vec::new();
        let run = engine.state().and_then(|mut s| {
            let input = engine.input_tensor(Some(&p.bytes), Some(&p.floats))?;
            engine.run(&mut s, input, &mut out)
        });
        if let Err(e) = run {
            return (Outcome::Declined, format!("{e:#}"));
        }
        match close(&out, &p.expected) {
            Ok(()) => (Outcome::Passed, String::new()),
            Err(e) => (Outcome::Failed, e),
        }
    }));
    result.unwrap_or_else(|_| (Outcome::Failed, "panicked".into()))
}

#[test]
fn onnx_backend_node_tests() {
    let dir = node_tests_dir();
    let entries = std::fs::read_dir(&dir).unwrap_or_else(|e| {
        panic!(
            "ONNX's node tests are not at {} ({e}): ./scripts/setup installs them into \
             .onnx-tests (or set D3RQ_ONNX_NODE_TESTS)",
            dir.display()
        )
    });
    let mut cases: Vec<PathBuf> = entries.filter_map(|e| e.ok().map(|e| e.path())).collect();
    cases.sort();
    // Quiet the panics the runner catches (they are counted and listed as failures).
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    let mut rows: BTreeMap<String, Row> = BTreeMap::new();
    for case in &cases {
        let name = case
            .file_name()
            .unwrap_or_default()
            .to_string_lossy()
            .to_string();
        let Ok(bytes) = std::fs::read(case.join("model.onnx")) else {
            continue;
        };
        let Ok(model) = pb::ModelProto::decode(bytes.as_slice()) else {
            continue;
        };
        let Some(op) = model
            .graph
            .as_ref()
            .and_then(|g| claimed_operator(g, &name))
        else {
            continue;
        };
        let row = rows.entry(op).or_default();
        let mut sets: Vec<PathBuf> = std::fs::read_dir(case)
            .into_iter()
            .flatten()
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.is_dir())
            .collect();
        sets.sort();
        for set in sets {
            let prepared = match prepare(&model, &set) {
                Ok(p) => p,
                Err(why) => {
                    row.not_applicable += 1;
                    row.not_applicable_because.push(format!("{name}: {why}"));
                    continue;
                }
            };
            let (native, why) = run_native(&prepared);
            row.native[native as usize] += 1;
            if native == Outcome::Failed {
                row.failures.push(format!("native {name}: {why}"));
            }
            if native == Outcome::Declined {
                row.declined_because.push(format!("{name}: {why}"));
            }
            let (tract, why) = run_tract(&prepared);
            row.tract[tract as usize] += 1;
            if tract == Outcome::Failed {
                row.failures.push(format!("tract {name}: {why}"));
            }
        }
    }
    std::panic::set_hook(hook);

    let mut table = String::from(
        "| operator | native passed | native declined | native failed | tract passed | tract declined | tract failed | not applicable |\n|---|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for (op, r) in &rows {
        table += &format!(
            "| {op} | {} | {} | {} | {} | {} | {} | {} |\n",
            r.native[0],
            r.native[1],
            r.native[2],
            r.tract[0],
            r.tract[1],
            r.tract[2],
            r.not_applicable
        );
    }
    let failures: Vec<&String> = rows.values().flat_map(|r| &r.failures).collect();
    let declines: Vec<&String> = rows.values().flat_map(|r| &r.declined_because).collect();
    let listing: String = failures
        .iter()
        .map(|f| format!("- failed: {f}\n"))
        .chain(declines.iter().map(|d| format!("- native declined: {d}\n")))
        .chain(
            rows.values()
                .flat_map(|r| &r.not_applicable_because)
                .map(|n| format!("- not applicable: {n}\n")),
        )
        .collect();
    eprintln!("{table}\n{listing}");
    let out = Path::new(env!("CARGO_MANIFEST_DIR")).join("../target/onnx-conformance.md");
    let _ = std::fs::write(&out, format!("{table}\n{listing}"));

    let registered: Vec<&str> = native_operators().collect();
    assert!(
        rows.len() >= registered.len() / 2,
        "only {} operators found cases in {}",
        rows.len(),
        dir.display()
    );
    let native_failures: Vec<&&String> = failures
        .iter()
        .filter(|f| f.starts_with("native"))
        .collect();
    assert!(
        native_failures.is_empty(),
        "the native engine gets {} ONNX node tests wrong:\n{native_failures:#?}",
        native_failures.len()
    );
}
