//! ONNX export parity: the exported file, run by the runtime (tract's plan and the native
//! engine), computes what libtorch computes; its metadata round-trips through
//! `runtime::Policy::load`; the export refuses bad inputs; `trainer export` works on a run
//! directory.

mod common;

use std::path::Path;
use trainer::obs_shape::ObsShape;

use prost::Message;
use runtime::contract::{self, ObsKind, PolicyMetadata};
use runtime::{EngineChoice, EngineKind, LoadOptions, RuntimeError};
use tch::{Device, Tensor};
use tract_onnx::pb;
use trainer::agent::{Agent, AgentSpec, Policy};
use trainer::checkpoint::{self, Counters, TrainState, CHECKPOINT_FILE};
use trainer::config::{Config, Precision, UserLayers};
use trainer::csv_log::{CsvLog, Row};
use trainer::export::{export_policy, export_policy_with, ExportError, ExportOptions};
use trainer::rng::Rng;
use trainer::run_dir::EVAL_CSV;

use common::scratch;

/// The bound on |tract − tch| over 100 random observations.
const TOLERANCE: f32 = 1e-5;
const OBSERVATIONS: usize = 100;

fn config(task: &str, obs: &str) -> Config {
    Config::resolve(&UserLayers {
        sets: vec![format!("task={task}"), format!("obs={obs}")],
        ..Default::default()
    })
    .unwrap()
}

fn task_env(task: &str) -> dmc::Env {
    dmc::Env::new(dmc::suite::get(task).unwrap(), &trainer::env::xml_dir()).unwrap()
}

fn state_shape(task: &str) -> (ObsShape, usize) {
    let env = task_env(task);
    (
        ObsShape::State {
            dim: env.observation_spec().len,
        },
        env.action_spec().len(),
    )
}

/// Orthogonal weights (the networks' own init), then random biases and LayerNorm parameters
/// so that a transposed, swapped or dropped bias or norm parameter changes the output, and a
/// last layer scaled so the actions spread over tanh's range as a trained policy's do (at
/// init they stay within about ±0.1).
fn random_policy(config: &Config, obs: ObsShape, actions: usize, seed: i64) -> Policy {
    random_policy_with(f32_spec(config, obs, actions), seed)
}

/// The configuration's spec computing in f32: the parity tests compare with libtorch's f32
/// forward (the default `auto` precision computes in bf16 on CPUs that have it).
fn f32_spec(config: &Config, obs: ObsShape, actions: usize) -> AgentSpec {
    let mut spec = AgentSpec::from_config(config, obs, actions);
    spec.precision = Precision::F32;
    spec.mlp_precision = Precision::F32;
    spec
}

fn random_policy_with(spec: AgentSpec, seed: i64) -> Policy {
    tch::manual_seed(seed);
    let policy = Policy::new(spec, Device::Cpu);
    policy.spread_weights();
    policy
}

fn metadata(task: &str, obs: ObsShape, actions: usize) -> PolicyMetadata {
    let env = task_env(task);
    let spec = env.action_spec();
    assert_eq!(spec.len(), actions);
    let (obs_kind, obs_shape, frame_stack) = obs.contract_form();
    PolicyMetadata {
        task: task.into(),
        obs_kind,
        obs_shape,
        frame_stack,
        action_repeat: 2,
        action_low: spec.minimum.iter().map(|&v| v as f32).collect(),
        action_high: spec.maximum.iter().map(|&v| v as f32).collect(),
        frames_trained: 123_456,
        last_eval_return: Some(817.625),
        version: contract::PROJECT_VERSION.into(),
    }
}

/// `n` random observations as one batch tensor and as host rows.
enum Batch {
    Pixels(Vec<u8>),
    State(Vec<f32>),
}

fn random_batch(obs: ObsShape, n: usize, seed: u64) -> (Tensor, Batch) {
    let shape = obs.batch_shape(n as i64);
    let len: i64 = shape.iter().product();
    let mut rng = Rng::new(seed);
    match obs {
        ObsShape::Pixels { .. } => {
            let v: Vec<u8> = (0..len).map(|_| rng.below(256) as u8).collect();
            (
                Tensor::from_slice(&v).view(shape.as_slice()),
                Batch::Pixels(v),
            )
        }
        ObsShape::State { .. } => {
            // Scaled so the state trunk's LayerNorm sees more than unit-scale inputs.
            let mut v = vec![0.0f32; len as usize];
            rng.fill_normal(&mut v);
            v.iter_mut().for_each(|x| *x *= 3.0);
            (
                Tensor::from_slice(&v).view(shape.as_slice()),
                Batch::State(v),
            )
        }
    }
}

/// max |runtime − expected| over the batch, with the file loaded on `engine`.
fn runtime_max_diff(
    path: &Path,
    engine: EngineChoice,
    batch: &Batch,
    n: usize,
    expected: &[f32],
) -> (f32, EngineKind) {
    let opts = LoadOptions {
        engine,
        // The tract run is the reference itself; the native run is cross-checked at load.
        verify: engine != EngineChoice::Tract,
        ..LoadOptions::default()
    };
    let mut policy = runtime::Policy::load_with(path, &opts).unwrap();
    let kind = policy.info().engine;
    let a = expected.len() / n;
    let mut worst = 0.0f32;
    for i in 0..n {
        let out = match batch {
            Batch::Pixels(v) => {
                let k = v.len() / n;
                policy.act(&v[i * k..(i + 1) * k]).unwrap().to_vec()
            }
            Batch::State(v) => {
                let k = v.len() / n;
                policy.act(&v[i * k..(i + 1) * k]).unwrap().to_vec()
            }
        };
        assert_eq!(out.len(), a);
        for (g, e) in out.iter().zip(&expected[i * a..(i + 1) * a]) {
            let d = (g - e).abs();
            assert!(!d.is_nan(), "observation {i}: {out:?}");
            worst = worst.max(d);
        }
    }
    (worst, kind)
}

/// The reference actions must be informative: spread out, mostly away from tanh's saturation,
/// or agreement would say little.
fn assert_informative(actions: &[f32]) {
    let n = actions.len() as f32;
    let mean = actions.iter().sum::<f32>() / n;
    let std = (actions.iter().map(|a| (a - mean).powi(2)).sum::<f32>() / n).sqrt();
    let unsaturated = actions.iter().filter(|a| a.abs() < 0.99).count() as f32 / n;
    assert!(
        std > 0.15 && unsaturated > 0.5,
        "reference actions are degenerate: std {std}, unsaturated {unsaturated}"
    );
    println!(
        "reference actions: std {std:.3}, {:.0}% with |a| < 0.99",
        100.0 * unsaturated
    );
}

fn parity(config: &Config, task: &str, obs: ObsShape, actions: usize, name: &str) {
    tch::set_num_threads(1);
    let policy = random_policy(config, obs, actions, 7);
    let meta = metadata(task, obs, actions);
    let dir = scratch(name);
    let path = dir.join(format!("{name}.onnx"));
    let report = export_policy(&policy, &meta, &path).unwrap();
    assert_eq!(
        report.engine,
        EngineKind::Native,
        "{:?}",
        report.native_unavailable
    );

    let (batch_tensor, batch) = random_batch(obs, OBSERVATIONS, 11);
    let expected = Vec::<f32>::try_from(policy.act_mean(&batch_tensor).flatten(0, -1)).unwrap();
    assert_eq!(expected.len(), OBSERVATIONS * actions);
    assert_informative(&expected);

    let (tract, k1) = runtime_max_diff(&path, EngineChoice::Tract, &batch, OBSERVATIONS, &expected);
    let (native, k2) =
        runtime_max_diff(&path, EngineChoice::Native, &batch, OBSERVATIONS, &expected);
    assert_eq!((k1, k2), (EngineKind::Tract, EngineKind::Native));
    println!(
        "{name}: {OBSERVATIONS} observations, max |tract − tch| {tract:.3e}, max |native − tch| \
         {native:.3e}, export check {:.3e} ({} B, {} nodes)",
        report.max_abs_diff, report.bytes, report.nodes
    );
    assert!(tract <= TOLERANCE, "tract differs from tch by {tract}");
    assert!(
        native <= TOLERANCE,
        "native engine differs from tch by {native}"
    );
}

#[test]
fn pixel_policy_matches_libtorch() {
    let config = config("walker_walk", "pixels");
    let obs = ObsShape::Pixels {
        stack: 3,
        height: 84,
        width: 84,
    };
    parity(&config, "walker_walk", obs, 6, "pixels");
}

#[test]
fn state_policy_matches_libtorch() {
    let config = config("cartpole_swingup", "state");
    let (obs, actions) = state_shape("cartpole_swingup");
    parity(&config, "cartpole_swingup", obs, actions, "state");
}

fn ops(model: &pb::ModelProto) -> Vec<&str> {
    model
        .graph
        .as_ref()
        .unwrap()
        .node
        .iter()
        .map(|n| n.op_type.as_str())
        .collect()
}

#[test]
fn the_file_follows_the_contract() {
    tch::set_num_threads(1);
    let config = config("walker_walk", "pixels");
    let obs = ObsShape::Pixels {
        stack: 3,
        height: 84,
        width: 84,
    };
    let policy = random_policy(&config, obs, 6, 3);
    let dir = scratch("contract");
    let path = dir.join("walker.onnx");
    export_policy(&policy, &metadata("walker_walk", obs, 6), &path).unwrap();
    let model = pb::ModelProto::decode(std::fs::read(&path).unwrap().as_slice()).unwrap();
    assert_eq!(model.ir_version, contract::IR_VERSION);
    assert_eq!(model.opset_import.len(), 1);
    assert_eq!(model.opset_import[0].version, contract::OPSET);
    assert_eq!(
        ops(&model),
        [
            "Cast",
            "Div",
            "Sub",
            "Conv",
            "Relu",
            "Conv",
            "Relu",
            "Conv",
            "Relu",
            "Conv",
            "Relu",
            "Flatten",
            "Gemm",
            "LayerNormalization",
            "Tanh",
            "Gemm",
            "Relu",
            "Gemm",
            "Relu",
            "Gemm",
            "Tanh",
        ]
    );
    let graph = model.graph.as_ref().unwrap();
    let (input, output) = (&graph.input[0], &graph.output[0]);
    assert_eq!(
        (input.name.as_str(), output.name.as_str()),
        (contract::INPUT_NAME, contract::OUTPUT_NAME)
    );
    let tensor_type = |v: &pb::ValueInfoProto| match v.r#type.as_ref().unwrap().value.as_ref() {
        Some(pb::type_proto::Value::TensorType(t)) => {
            let dims: Vec<i64> = t
                .shape
                .as_ref()
                .unwrap()
                .dim
                .iter()
                .map(|d| match d.value {
                    Some(pb::tensor_shape_proto::dimension::Value::DimValue(v)) => v,
                    _ => -1,
                })
                .collect();
            (t.elem_type, dims)
        }
        _ => panic!("not a tensor type"),
    };
    use pb::tensor_proto::DataType;
    assert_eq!(
        tensor_type(input),
        (DataType::Uint8 as i32, vec![1, 9, 84, 84])
    );
    assert_eq!(tensor_type(output), (DataType::Float as i32, vec![1, 6]));
    // Staged files are gone.
    let names: Vec<_> = std::fs::read_dir(&*dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names, ["walker.onnx"]);

    let state_config = self::config("cartpole_swingup", "state");
    let (sobs, sa) = state_shape("cartpole_swingup");
    let state = random_policy(&state_config, sobs, sa, 3);
    let spath = dir.join("cartpole.onnx");
    export_policy(&state, &metadata("cartpole_swingup", sobs, sa), &spath).unwrap();
    let model = pb::ModelProto::decode(std::fs::read(&spath).unwrap().as_slice()).unwrap();
    assert_eq!(
        ops(&model),
        [
            "Gemm",
            "LayerNormalization",
            "Tanh",
            "Gemm",
            "Relu",
            "Gemm",
            "Relu",
            "Gemm",
            "Tanh"
        ]
    );
    let graph = model.graph.as_ref().unwrap();
    let ObsShape::State { dim } = sobs else {
        unreachable!()
    };
    assert_eq!(
        tensor_type(&graph.input[0]),
        (DataType::Float as i32, vec![1, dim as i64])
    );
}

#[test]
fn metadata_round_trips_and_a_wrong_task_is_refused() {
    tch::set_num_threads(1);
    let config = config("cartpole_swingup", "state");
    let (obs, actions) = state_shape("cartpole_swingup");
    let policy = random_policy(&config, obs, actions, 5);
    let mut meta = metadata("cartpole_swingup", obs, actions);
    // Values whose text form must round-trip exactly.
    meta.last_eval_return = Some(std::f64::consts::PI * 100.0);
    meta.frames_trained = 3_100_002;
    meta.action_repeat = 8;
    let dir = scratch("metadata");
    let path = dir.join("cartpole.onnx");
    export_policy(&policy, &meta, &path).unwrap();

    let loaded = runtime::Policy::load(&path).unwrap();
    assert_eq!(loaded.info().metadata.as_ref(), Some(&meta));
    assert_eq!(loaded.info().task.as_deref(), Some("cartpole_swingup"));
    assert_eq!(loaded.info().input_name, contract::INPUT_NAME);
    assert_eq!(loaded.info().output_name, contract::OUTPUT_NAME);

    runtime::Policy::load_for_task(&path, "cartpole_swingup").unwrap();
    let err = runtime::Policy::load_for_task(&path, "walker_walk").unwrap_err();
    assert!(
        matches!(&err, RuntimeError::TaskMismatch { expected, found, .. }
            if expected == "walker_walk" && found == "cartpole_swingup"),
        "{err}"
    );
    let text = err.to_string();
    assert!(
        text.contains("walker_walk") && text.contains("cartpole_swingup"),
        "{text}"
    );
    let err = runtime::Policy::load_with(
        &path,
        &LoadOptions {
            obs_kind: Some(ObsKind::Pixels),
            ..LoadOptions::default()
        },
    )
    .unwrap_err();
    assert!(matches!(err, RuntimeError::ObsKindMismatch { .. }), "{err}");

    // Without an evaluation the key is absent and reads back as None.
    meta.last_eval_return = None;
    export_policy(&policy, &meta, &path).unwrap();
    let loaded = runtime::Policy::load(&path).unwrap();
    assert_eq!(
        loaded.info().metadata.as_ref().unwrap().last_eval_return,
        None
    );
}

#[test]
fn bad_exports_are_refused_and_leave_no_file() {
    tch::set_num_threads(1);
    let config = config("cartpole_swingup", "state");
    let (obs, actions) = state_shape("cartpole_swingup");
    let policy = random_policy(&config, obs, actions, 9);
    let dir = scratch("refused");
    let path = dir.join("bad.onnx");
    let good = metadata("cartpole_swingup", obs, actions);

    let mut wrong_actions = good.clone();
    wrong_actions.action_low = vec![-1.0; actions + 1];
    wrong_actions.action_high = vec![1.0; actions + 1];
    let err = export_policy(&policy, &wrong_actions, &path).unwrap_err();
    assert!(matches!(err, ExportError::MetadataMismatch(_)), "{err}");

    let mut wrong_shape = good.clone();
    wrong_shape.obs_shape = vec![good.obs_shape[0] + 1];
    let err = export_policy(&policy, &wrong_shape, &path).unwrap_err();
    assert!(err.to_string().contains("observations of shape"), "{err}");

    let mut invalid = good.clone();
    invalid.action_low[0] = 2.0;
    let err = export_policy(&policy, &invalid, &path).unwrap_err();
    assert!(matches!(err, ExportError::Metadata(_)), "{err}");

    // A diverged weight: named, and nothing written.
    tch::no_grad(|| {
        let (_, w) = policy
            .named_weights()
            .into_iter()
            .find(|(n, _)| n == "actor.policy.2.weight")
            .unwrap();
        let _ = w.get(0).get(3).fill_(f64::NAN);
    });
    let err = export_policy(&policy, &good, &path).unwrap_err();
    let text = err.to_string();
    assert!(
        matches!(err, ExportError::NonFiniteWeight { .. })
            && text.contains("actor.policy.2.weight"),
        "{text}"
    );
    assert_eq!(
        std::fs::read_dir(&*dir).unwrap().count(),
        0,
        "no file may be left"
    );
}

#[test]
fn a_tolerance_it_cannot_meet_keeps_the_old_file() {
    tch::set_num_threads(1);
    let config = config("cartpole_swingup", "state");
    let (obs, actions) = state_shape("cartpole_swingup");
    let policy = random_policy(&config, obs, actions, 13);
    let meta = metadata("cartpole_swingup", obs, actions);
    let dir = scratch("tolerance");
    let path = dir.join("p.onnx");
    std::fs::write(&path, b"previous").unwrap();
    // A negative tolerance fails any comparison: the check's refusal path.
    let opts = ExportOptions {
        tolerance: -1.0,
        ..ExportOptions::default()
    };
    let err = export_policy_with(&policy, &meta, &path, &opts).unwrap_err();
    assert!(matches!(err, ExportError::Verify { .. }), "{err}");
    assert_eq!(std::fs::read(&path).unwrap(), b"previous");
    assert_eq!(std::fs::read_dir(&*dir).unwrap().count(), 1);
}

#[test]
fn a_bf16_policy_exports_its_f32_master_weights() {
    tch::set_num_threads(1);
    let config = config("walker_walk", "pixels");
    let obs = ObsShape::Pixels {
        stack: 3,
        height: 84,
        width: 84,
    };
    let mut spec = f32_spec(&config, obs, 6);
    spec.precision = Precision::Bf16;
    spec.mlp_precision = Precision::Bf16;
    let bf16 = random_policy_with(spec, 17);
    let dir = scratch("bf16");
    let path = dir.join("walker.onnx");
    // The export's own check compares with the policy's f32 twin.
    let report = export_policy(&bf16, &metadata("walker_walk", obs, 6), &path).unwrap();
    assert!(report.max_abs_diff <= TOLERANCE, "{report:?}");

    let mut f32_twin = Policy::new(f32_spec(&config, obs, 6), Device::Cpu);
    f32_twin
        .load_host_weights(&bf16.host_weights().unwrap())
        .unwrap();
    let (batch_tensor, batch) = random_batch(obs, 20, 5);
    let expected = Vec::<f32>::try_from(f32_twin.act_mean(&batch_tensor).flatten(0, -1)).unwrap();
    let (native, _) = runtime_max_diff(&path, EngineChoice::Native, &batch, 20, &expected);
    let bf16_actions = Vec::<f32>::try_from(bf16.act_mean(&batch_tensor).flatten(0, -1)).unwrap();
    let bf16_gap = bf16_actions
        .iter()
        .zip(&expected)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0f32, f32::max);
    println!("bf16 policy: max |native − f32 twin| {native:.3e}; bf16 forward is {bf16_gap:.3e} from f32");
    assert!(native <= TOLERANCE, "{native}");
}

/// A run directory as training leaves it: config, checkpoint (every agent tensor, counters,
/// config), evaluation log.
fn fake_run(dir: &Path, config: &Config, agent: &Agent, step: u64, eval: &[(u64, f64)]) {
    trainer::run_dir::write_config(dir, config).unwrap();
    let state = TrainState {
        counters: Counters {
            global_step: step,
            global_episode: 3,
            updates: 10,
            wall_seconds: 1.0,
            resumes: 0,
        },
        sampler_rng: Rng::new(1),
        actor_rngs: vec![Rng::new(2)],
        config_toml: config.to_toml(),
        last_eval_frame: eval.last().map(|e| e.0),
        has_replay: false,
        broker: None,
    };
    checkpoint::save(&dir.join(CHECKPOINT_FILE), &state, &agent.state_tensors()).unwrap();
    let mut log = CsvLog::open(&dir.join(EVAL_CSV)).unwrap();
    for &(frame, ret) in eval {
        log.write(&Row {
            frame,
            episode_return: ret,
            ..Default::default()
        })
        .unwrap();
    }
}

#[test]
fn trainer_export_writes_a_run_policy() {
    tch::set_num_threads(1);
    let config = config("cartpole_swingup", "state");
    let (obs, actions) = state_shape("cartpole_swingup");
    tch::manual_seed(21);
    // The agent computes in f32 for the comparison below; the run's stored config keeps its
    // default precision, which the export must override to f32 by itself.
    let agent = Agent::new(f32_spec(&config, obs, actions), Device::Cpu);
    tch::no_grad(|| {
        for (name, mut t) in agent.policy.named_weights() {
            if name.ends_with(".bias") {
                t.copy_(&(t.randn_like() * 0.1));
            }
        }
    });
    let run = scratch("run");
    fake_run(&run, &config, &agent, 2500, &[(0, 12.5), (4000, 250.75)]);
    let out = run.join("models").join("cartpole_swingup.onnx");

    let status = std::process::Command::new(env!("CARGO_BIN_EXE_trainer"))
        .args(["export", "--run"])
        .arg(&*run)
        .arg("--out")
        .arg(&out)
        .env("OMP_WAIT_POLICY", "PASSIVE")
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&status.stdout);
    assert!(
        status.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&status.stderr)
    );
    assert!(
        stdout.contains("wrote") && stdout.contains("native engine"),
        "{stdout}"
    );

    let mut loaded = runtime::Policy::load_for_task(&out, "cartpole_swingup").unwrap();
    let meta = loaded.info().metadata.clone().unwrap();
    assert_eq!(meta.frames_trained, 2500 * config.action_repeat as u64);
    assert_eq!(meta.last_eval_return, Some(250.75));
    assert_eq!(meta.action_repeat as usize, config.action_repeat);
    assert_eq!(meta.obs_kind, ObsKind::State);
    assert_eq!(meta.version, contract::PROJECT_VERSION);
    let (batch_tensor, batch) = random_batch(obs, 8, 4);
    let expected =
        Vec::<f32>::try_from(agent.policy.act_mean(&batch_tensor).flatten(0, -1)).unwrap();
    let Batch::State(rows) = batch else {
        unreachable!()
    };
    let s = rows.len() / 8;
    for i in 0..8 {
        let got = loaded.act(&rows[i * s..(i + 1) * s]).unwrap();
        for (g, e) in got.iter().zip(&expected[i * actions..(i + 1) * actions]) {
            assert!((g - e).abs() <= TOLERANCE, "{got:?} vs {expected:?}");
        }
    }

    // An explicit checkpoint outside a run directory: no evaluation log beside it.
    let elsewhere = scratch("ckpt-only");
    std::fs::copy(run.join(CHECKPOINT_FILE), elsewhere.join("c.d3rq")).unwrap();
    let out2 = elsewhere.join("p.onnx");
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_trainer"))
        .arg("export")
        .arg("--checkpoint")
        .arg(elsewhere.join("c.d3rq"))
        .arg("--out")
        .arg(&out2)
        .env("OMP_WAIT_POLICY", "PASSIVE")
        .output()
        .unwrap();
    assert!(
        status.status.success(),
        "{}",
        String::from_utf8_lossy(&status.stderr)
    );
    let meta2 = runtime::Policy::load(&out2)
        .unwrap()
        .info()
        .metadata
        .clone()
        .unwrap();
    assert_eq!(meta2.last_eval_return, None);
    assert_eq!(meta2.frames_trained, meta.frames_trained);
}

#[test]
fn trainer_export_names_what_is_missing() {
    let empty = scratch("empty-run");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_trainer"))
        .args(["export", "--run"])
        .arg(&*empty)
        .args(["--out", "unused.onnx"])
        .env("OMP_WAIT_POLICY", "PASSIVE")
        .output()
        .unwrap();
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains(CHECKPOINT_FILE), "{stderr}");

    // A truncated checkpoint is reported as such.
    std::fs::write(empty.join(CHECKPOINT_FILE), b"D3RQ").unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_trainer"))
        .args(["export", "--run"])
        .arg(&*empty)
        .args(["--out", "unused.onnx"])
        .env("OMP_WAIT_POLICY", "PASSIVE")
        .output()
        .unwrap();
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains(CHECKPOINT_FILE), "{stderr}");
    assert!(!Path::new("unused.onnx").exists());
}
