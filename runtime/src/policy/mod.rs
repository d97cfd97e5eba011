//! Loading a policy and running it, one observation at a time; [`swap`]: new versions for a
//! running policy.

mod swap;

use crate::contract::{ElemType, ObsKind, PolicyMetadata};
use crate::engine::buffers::Buffers;
use crate::engine::compile;
use crate::engine::kernels::{self, Isa};
use crate::engine::program::InputSlot;
use crate::engine::team::Team;
use crate::engine::{
    outputs_agree, outputs_close, probe_observation, EngineKind, Program, TractEngine,
};
use crate::error::{Result, RuntimeError};
use crate::model_file::{self, format_dims, ModelFile};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use swap::{Offered, PolicySide};
use tract_onnx::prelude::TypedSimpleState;

pub use swap::PolicyUpdater;

/// Which engine [`Policy::load_with`] should use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum EngineChoice {
    /// The native engine when it covers the graph, else tract.
    #[default]
    Auto,
    /// The native engine only; a graph it does not cover is an error.
    Native,
    /// tract's plan only (a reference; allocates per call).
    Tract,
}

/// How the native engine stores the weights of dense layers ([`LoadOptions::dense_weights`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum WeightPrecision {
    /// f32: the exact computation of the graph (the default).
    #[default]
    F32,
    /// bfloat16 weights, f32 arithmetic and activations (opt-in, approximate). A batch-one
    /// dense layer streams each weight once per call, so halving the bytes halves what bounds
    /// its time; convolutions stay f32 (they are bound by arithmetic). Each weight is rounded
    /// to 8 significant bits; the actions move by what the runtime README measures
    /// ("bf16 dense weights"), and the load-time check against tract allows
    /// [`BF16_TOLERANCE`]. Runs on any AVX-512 or AVX2 CPU (no bf16 instructions needed).
    Bf16,
}

impl WeightPrecision {
    /// `f32` or `bf16`.
    pub fn name(self) -> &'static str {
        match self {
            WeightPrecision::F32 => "f32",
            WeightPrecision::Bf16 => "bf16",
        }
    }
}

/// The largest difference from tract's f32 outputs (relative above 1) the load-time check
/// accepts from a policy with bf16 dense weights.
pub const BF16_TOLERANCE: f32 = 1e-2;

/// Options for [`Policy::load_with`].
#[derive(Debug, Clone)]
pub struct LoadOptions {
    /// Task the caller will run; a file whose metadata names another task is refused. For a
    /// file without d3rq metadata this is the task it is assumed to be for.
    pub task: Option<String>,
    /// Observation kind the caller will feed; refused if the file says otherwise. For a file
    /// without metadata, `None` guesses from the input rank (4: pixels, 2: state).
    pub obs_kind: Option<ObsKind>,
    /// Engine to use.
    pub engine: EngineChoice,
    /// Run one observation through both engines at load and refuse the native program if
    /// they disagree (costs the tract optimisation at load; on by default).
    pub verify: bool,
    /// How the native engine stores dense-layer weights. [`WeightPrecision::Bf16`] needs
    /// the native engine: a graph it cannot run is refused rather than run in f32 on tract.
    pub dense_weights: WeightPrecision,
    /// Observations per call (default 1). Above 1 the graph's batch dimension must be
    /// symbolic (or fixed at this number): [`Policy::act`] then takes that many observations
    /// one after another and returns as many actions. The native engine runs its program
    /// once per observation, checked at load (with `verify`) against tract's plan for the
    /// whole batch; a graph whose rows depend on each other fails that check.
    pub batch: usize,
}

impl Default for LoadOptions {
    fn default() -> Self {
        LoadOptions {
            task: None,
            obs_kind: None,
            engine: EngineChoice::Auto,
            verify: true,
            dense_weights: WeightPrecision::F32,
            batch: 1,
        }
    }
}

impl LoadOptions {
    /// Options expecting `task`.
    pub fn for_task(task: impl Into<String>) -> Self {
        LoadOptions {
            task: Some(task.into()),
            ..Self::default()
        }
    }
}

/// What a loaded policy is and how it runs.
#[derive(Debug, Clone)]
pub struct PolicyInfo {
    /// The file it was loaded from.
    pub path: PathBuf,
    /// The graph's input name.
    pub input_name: String,
    /// The graph's output name.
    pub output_name: String,
    /// Element type of the input.
    pub input_type: ElemType,
    /// Input shape of one call, batch dimension included ([`LoadOptions::batch`], 1 by default).
    pub input_shape: Vec<usize>,
    /// Action dimensions of one observation.
    pub action_dim: usize,
    /// Observations per call ([`LoadOptions::batch`]).
    pub batch: usize,
    /// The name of the graph's symbolic batch dimension, bound to [`PolicyInfo::batch`]
    /// (`Some("")` when unnamed); `None` when the graph's batch is fixed.
    pub batch_symbol: Option<String>,
    /// Observation kind.
    pub obs_kind: ObsKind,
    /// Task, from the metadata or the caller.
    pub task: Option<String>,
    /// The d3rq metadata, when the file has it.
    pub metadata: Option<PolicyMetadata>,
    /// The engine that runs it.
    pub engine: EngineKind,
    /// Why the native engine was not used, when it was not.
    pub native_unavailable: Option<String>,
    /// The native engine's kernel path (when it runs the policy).
    pub kernels: Option<Isa>,
    /// How the dense layers' weights are stored (f32 on tract).
    pub dense_weights: WeightPrecision,
    /// Why tract runs the graph unoptimised, when it runs it so (its optimiser changed the
    /// results on a test observation).
    pub tract_unoptimised: Option<String>,
}

impl PolicyInfo {
    /// Elements in the observations of one call (one observation unless loaded with a
    /// larger [`LoadOptions::batch`]).
    pub fn obs_len(&self) -> usize {
        self.input_shape.iter().product()
    }

    /// Values in the actions of one call: `batch × action_dim`.
    pub fn action_len(&self) -> usize {
        self.batch * self.action_dim
    }
}

/// A loaded, optimised policy: immutable and shared (`Arc`) between the threads that run
/// it, each with its own [`Policy`] (buffers or tract state).
#[derive(Debug)]
pub struct PolicyModel {
    info: PolicyInfo,
    engine: Engine,
}

/// The engine that runs a model: one of them, always.
#[derive(Debug)]
enum Engine {
    Native(Program),
    Tract(TractEngine),
}

/// An observation passed to [`Policy::act`]: raw bytes or floats, C order, batch
/// dimension excluded.
#[derive(Debug, Clone, Copy)]
pub enum Obs<'a> {
    /// Bytes (pixels; converted to float for a float model).
    U8(&'a [u8]),
    /// Floats (state vectors, or float pixel models).
    F32(&'a [f32]),
}

impl<'a> From<&'a [u8]> for Obs<'a> {
    fn from(v: &'a [u8]) -> Self {
        Obs::U8(v)
    }
}
impl<'a> From<&'a [f32]> for Obs<'a> {
    fn from(v: &'a [f32]) -> Self {
        Obs::F32(v)
    }
}
impl<'a> From<&'a Vec<u8>> for Obs<'a> {
    fn from(v: &'a Vec<u8>) -> Self {
        Obs::U8(v)
    }
}
impl<'a> From<&'a Vec<f32>> for Obs<'a> {
    fn from(v: &'a Vec<f32>) -> Self {
        Obs::F32(v)
    }
}
impl<'a, const N: usize> From<&'a [u8; N]> for Obs<'a> {
    fn from(v: &'a [u8; N]) -> Self {
        Obs::U8(v)
    }
}
impl<'a, const N: usize> From<&'a [f32; N]> for Obs<'a> {
    fn from(v: &'a [f32; N]) -> Self {
        Obs::F32(v)
    }
}

pub(crate) enum State {
    /// The native program's buffers; `actions` gathers each observation's action when a
    /// call holds several (empty for a batch of one).
    Native { bufs: Buffers, actions: Vec<f32> },
    Tract {
        state: Box<TypedSimpleState>,
        out: Vec<f32>,
    },
}

/// A policy ready to act: a shared [`PolicyModel`] and this thread's working memory.
///
/// ```no_run
/// # fn main() -> Result<(), runtime::RuntimeError> {
/// let mut policy = runtime::Policy::load("models/cartpole_swingup.onnx")?;
/// let obs = vec![0.0f32; policy.info().obs_len()];
/// let action = policy.act(&obs)?; // &[f32], one value per action dimension
/// # let _ = action; Ok(()) }
/// ```
pub struct Policy {
    model: Arc<PolicyModel>,
    state: State,
    /// Threads that compute each observation together ([`Policy::set_intra_threads`]).
    team: Option<Team>,
    /// The version it acts with ([`Policy::version`]).
    version: u64,
    /// Where offered versions wait, once [`Policy::updater`] made one.
    swap: Option<PolicySide>,
}

impl std::fmt::Debug for Policy {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Policy")
            .field("info", &self.model.info)
            .finish_non_exhaustive()
    }
}

impl Policy {
    /// Loads a policy with default options (any task; engine chosen automatically).
    pub fn load(path: impl AsRef<Path>) -> Result<Policy> {
        Self::load_with(path, &LoadOptions::default())
    }

    /// Loads a policy, refusing one whose metadata names another task than `task`.
    pub fn load_for_task(path: impl AsRef<Path>, task: &str) -> Result<Policy> {
        Self::load_with(path, &LoadOptions::for_task(task))
    }

    /// Loads a policy with `opts`.
    pub fn load_with(path: impl AsRef<Path>, opts: &LoadOptions) -> Result<Policy> {
        PolicyModel::load(path.as_ref(), opts)?.policy()
    }

    /// Loads a policy from the bytes of an ONNX file already in memory (a policy version
    /// received from a learner), `name` standing for its path in errors and in
    /// [`PolicyInfo::path`]. Weights in external data files are looked for beside `name`.
    pub fn load_bytes(bytes: &[u8], name: impl AsRef<Path>, opts: &LoadOptions) -> Result<Policy> {
        PolicyModel::load_bytes(bytes, name.as_ref(), opts)?.policy()
    }

    /// What the policy is.
    pub fn info(&self) -> &PolicyInfo {
        &self.model.info
    }

    /// The shared model, to make policies for other threads ([`PolicyModel::policy`]).
    pub fn model(&self) -> &Arc<PolicyModel> {
        &self.model
    }

    /// Computes each observation on `threads` threads together (1: the calling thread alone,
    /// the default): a latency mode for a control loop with a core to spare. Convolutions and
    /// large dense layers are shared out by output rows, with the same bits as one thread;
    /// the calling thread computes its share too. The `threads − 1` helpers spin for 1 ms
    /// after each observation, then park (so between observations of a loop faster than
    /// that, a core is busy); they take the scheduling policy and priority of the thread that
    /// calls this (call it after a real-time setup, e.g. `SCHED_FIFO`, of the control thread)
    /// and no CPU affinity. Native engine only.
    pub fn set_intra_threads(&mut self, threads: usize) -> Result<()> {
        let refuse = |reason: String| RuntimeError::IntraThreads { threads, reason };
        if threads == 0 {
            return Err(refuse("at least 1 is needed".into()));
        }
        if threads == 1 {
            self.team = None;
            return Ok(());
        }
        if !matches!(self.state, State::Native { .. }) {
            return Err(refuse(
                "this policy runs on tract, which computes an observation on one thread; \
                 the native engine shares one out"
                    .into(),
            ));
        }
        let cpus = std::thread::available_parallelism().map_or(1, |n| n.get());
        if threads > cpus {
            return Err(refuse(format!(
                "this process may use {cpus} CPU(s); more threads than that only wait for \
                 each other"
            )));
        }
        let scheduling = crate::realtime::current_scheduling();
        self.team = Some(
            Team::new(threads, move || crate::realtime::set_scheduling(scheduling))
                .map_err(refuse)?,
        );
        Ok(())
    }

    /// Threads that compute each observation (1 unless [`Policy::set_intra_threads`] set more).
    pub fn intra_threads(&self) -> usize {
        self.team.as_ref().map_or(1, Team::threads)
    }

    /// The version this policy acts with: 0 as loaded (or what [`Policy::set_version`] set),
    /// then each version it takes from its [`PolicyUpdater`].
    pub fn version(&self) -> u64 {
        self.version
    }

    /// Names the version this policy is (a learner's version number, say), before it runs.
    pub fn set_version(&mut self, version: u64) {
        self.version = version;
        if let Some(side) = &self.swap {
            side.mailbox.set_running(version);
        }
    }

    /// A handle through which other threads offer this policy new versions
    /// ([`PolicyUpdater::offer`]); each [`Policy::act`] first takes the newest one offered.
    /// Every updater of one policy feeds the same mailbox.
    pub fn updater(&mut self) -> PolicyUpdater {
        if let Some(side) = &self.swap {
            return PolicyUpdater::of(&side.mailbox);
        }
        let (updater, side) = PolicyUpdater::new(self.info(), self.version);
        self.swap = Some(side);
        updater
    }

    /// Takes the newest offered version, if one waits: two moves and two atomic operations.
    fn take_offered(&mut self) {
        let Some(side) = self.swap.take() else {
            return;
        };
        if let Some(mut offered) = side.mailbox.take() {
            std::mem::swap(&mut self.model, &mut offered.model);
            std::mem::swap(&mut self.state, &mut offered.state);
            std::mem::swap(&mut self.version, &mut offered.version);
            side.mailbox.retire(offered, self.version);
        }
        self.swap = Some(side);
    }

    /// This policy's model and working memory as a version to offer another policy.
    pub(crate) fn into_offered(self, version: u64) -> Offered {
        Offered {
            model: self.model,
            state: self.state,
            version,
        }
    }

    /// Computes the action for one observation (or, loaded with a batch of N, the N actions
    /// of N observations given one after another).
    ///
    /// The observation has [`PolicyInfo::obs_len`] elements (C order). Bytes are accepted by
    /// every model (converted to floats for a float model); floats only by float models.
    /// On the native engine this allocates nothing. Errors on a wrong size or type, a
    /// non-finite float observation, or a non-finite action.
    pub fn act<'a>(&mut self, obs: impl Into<Obs<'a>>) -> Result<&[f32]> {
        self.take_offered();
        let out = self.act_unchecked(obs.into())?;
        if let Some((index, &value)) = out.iter().enumerate().find(|(_, x)| !x.is_finite()) {
            return Err(RuntimeError::NonFiniteAction { index, value });
        }
        Ok(out)
    }

    /// `act` without the check of the output (the load-time cross-check compares NaNs too).
    fn act_unchecked(&mut self, obs: Obs<'_>) -> Result<&[f32]> {
        let info = &self.model.info;
        let expected = info.obs_len();
        let got = match obs {
            Obs::U8(v) => v.len(),
            Obs::F32(v) => v.len(),
        };
        if got != expected {
            return Err(RuntimeError::ObservationSize {
                expected,
                got,
                shape: info.input_shape.clone(),
            });
        }
        if let (ElemType::U8, Obs::F32(_)) = (info.input_type, obs) {
            return Err(RuntimeError::ObservationType {
                expected: ElemType::U8,
                got: ElemType::F32,
            });
        }
        if let Obs::F32(v) = obs {
            if let Some((index, &value)) = v.iter().enumerate().find(|(_, x)| !x.is_finite()) {
                return Err(RuntimeError::NonFiniteObservation { index, value });
            }
        }
        let out: &[f32] = match &mut self.state {
            State::Native { bufs, actions } => {
                let Engine::Native(program) = &self.model.engine else {
                    unreachable!("a native state is made for a native model only")
                };
                let batch = info.batch;
                if batch == 1 {
                    run_native(program, bufs, obs, self.team.as_ref())
                } else {
                    // One observation at a time through the batch-one program.
                    let (per_obs, per_action) = (expected / batch, info.action_dim);
                    for row in 0..batch {
                        let one = match obs {
                            Obs::U8(b) => Obs::U8(&b[row * per_obs..(row + 1) * per_obs]),
                            Obs::F32(f) => Obs::F32(&f[row * per_obs..(row + 1) * per_obs]),
                        };
                        let action = run_native(program, bufs, one, self.team.as_ref());
                        actions[row * per_action..(row + 1) * per_action].copy_from_slice(action);
                    }
                    actions
                }
            }
            State::Tract { state, out } => {
                let Engine::Tract(tract) = &self.model.engine else {
                    unreachable!("a tract state is made for a tract model only")
                };
                let input = match obs {
                    Obs::U8(b) => tract.input_tensor(Some(b), None),
                    Obs::F32(f) => tract.input_tensor(None, Some(f)),
                }
                .map_err(|e| RuntimeError::Inference(format!("{e:#}")))?;
                tract
                    .run(state, input, out)
                    .map_err(|e| RuntimeError::Inference(format!("{e:#}")))?;
                out
            }
        };
        Ok(out)
    }

    /// Runs the native program step by step on one observation, calling `each(step_index)`
    /// after each step (for per-step profiles). `None` when the policy runs on tract.
    pub fn run_observed(&mut self, bytes: &[u8], each: impl FnMut(usize)) -> Option<()> {
        let program = self.model.program()?;
        let State::Native { bufs, .. } = &mut self.state else {
            return None;
        };
        program.run_observed(bufs, bytes, each);
        Some(())
    }
}

/// Runs the native program on one observation: writes a float input into its buffer (bytes
/// go to the program directly), runs the steps, returns the action.
fn run_native<'b>(
    program: &Program,
    bufs: &'b mut Buffers,
    obs: Obs<'_>,
    team: Option<&Team>,
) -> &'b [f32] {
    let bytes: &[u8] = match (program.input, obs) {
        (InputSlot::U8, Obs::U8(b)) => b,
        (InputSlot::F32(buf), Obs::F32(f)) => {
            bufs.get_mut(buf)[..f.len()].copy_from_slice(f);
            &[]
        }
        (InputSlot::F32(buf), Obs::U8(b)) => {
            for (d, &s) in bufs.get_mut(buf).iter_mut().zip(b) {
                *d = f32::from(s);
            }
            &[]
        }
        (InputSlot::U8, Obs::F32(_)) => unreachable!("refused by act"),
    };
    match team {
        Some(team) => program.run_team(bufs, bytes, team),
        None => program.run(bufs, bytes),
    }
}

/// What a file's signature says the policy is: from its d3rq metadata, or from the caller
/// and the graph's input for a foreign file.
struct Signature {
    obs_kind: ObsKind,
    task: Option<String>,
    /// The input shape of one call (batch dimension [`LoadOptions::batch`]).
    input_shape: Vec<usize>,
    /// The action size the output declares, if it declares one.
    declared_action: Option<usize>,
}

/// The engines built for a graph: the native program (or why not) and tract's plan (when
/// it runs the policy or checks the native program).
struct Engines {
    isa: Isa,
    native: std::result::Result<Program, String>,
    tract: Option<TractEngine>,
}

fn bad_signature(path: &Path, what: String) -> RuntimeError {
    RuntimeError::BadSignature {
        path: path.to_path_buf(),
        what,
    }
}

fn prepare_error(path: &Path, reason: String) -> RuntimeError {
    RuntimeError::Prepare {
        path: path.to_path_buf(),
        reason,
    }
}

/// Reads what the policy is and checks it against what the caller asked for: the task and
/// observation kind, the batch (symbolic, or fixed at the one asked for), an output of shape
/// [batch, A].
fn resolve_signature(file: &ModelFile, path: &Path, opts: &LoadOptions) -> Result<Signature> {
    let sig = |what: String| bad_signature(path, what);
    let (obs_kind, task, input_shape) = match &file.metadata {
        Some(meta) => {
            if let Some(want) = &opts.task {
                if *want != meta.task {
                    return Err(RuntimeError::TaskMismatch {
                        path: path.to_path_buf(),
                        expected: want.clone(),
                        found: meta.task.clone(),
                    });
                }
            }
            if let Some(want) = opts.obs_kind {
                if want != meta.obs_kind {
                    return Err(RuntimeError::ObsKindMismatch {
                        path: path.to_path_buf(),
                        expected: want,
                        found: meta.obs_kind,
                    });
                }
            }
            (meta.obs_kind, Some(meta.task.clone()), meta.input_shape())
        }
        None => {
            let kind = foreign_obs_kind(file, opts).map_err(sig)?;
            (
                kind,
                opts.task.clone(),
                foreign_input_shape(file).map_err(sig)?,
            )
        }
    };
    let batch = opts.batch;
    if batch == 0 {
        return Err(sig(
            "a batch of 0 observations per call: use 1 or more".into()
        ));
    }
    let declared_batch = file.input_dims.first().copied().flatten();
    match declared_batch {
        Some(b) if b != batch && batch == 1 => {
            return Err(sig(format!(
                "input `{}` has a fixed batch of {b}; a policy acts on one observation (batch 1 or symbolic), or load it with a batch of {b}",
                file.input_name
            )))
        }
        Some(b) if b != batch => {
            return Err(sig(format!(
                "input `{}` has a fixed batch of {b}, not {batch}: {batch} observations per call need a graph exported with a symbolic (dynamic) batch dimension",
                file.input_name
            )))
        }
        _ => {}
    }
    let mut input_shape = input_shape;
    input_shape[0] = batch;
    let limit = crate::limits::MAX_OBSERVATION_ELEMENTS;
    if crate::limits::checked_numel(&input_shape).is_none_or(|n| n > limit) {
        return Err(sig(format!(
            "input `{}` is {} for {batch} observation(s) per call: more than the runtime's limit of {limit} elements (64 MiB as f32); export the model with the observation shape it runs on",
            file.input_name,
            format_dims(&input_shape.iter().map(|&d| Some(d)).collect::<Vec<_>>())
        )));
    }
    let declared_action = match file.output_dims.as_slice() {
        [b, a] if b.is_none_or(|b| b == 1 || b == batch) => *a,
        dims => {
            return Err(sig(format!(
                "output `{}` is {}; a policy outputs [1, A] (or [N, A])",
                file.output_name,
                format_dims(dims)
            )))
        }
    };
    Ok(Signature {
        obs_kind,
        task,
        input_shape,
        declared_action,
    })
}

/// The observation kind of a file without metadata: the caller's, or guessed from the rank.
fn foreign_obs_kind(file: &ModelFile, opts: &LoadOptions) -> std::result::Result<ObsKind, String> {
    let kind = opts
        .obs_kind
        .or_else(|| model_file::guess_obs_kind(&file.input_dims))
        .ok_or_else(|| {
            format!(
                "the file has no d3rq metadata and its input `{}` {} is neither [N, C, H, W] pixels nor [N, S] state; say which observation kind it takes",
                file.input_name,
                format_dims(&file.input_dims)
            )
        })?;
    if file.input_dims.len() != kind.rank() + 1 {
        return Err(format!(
            "{kind} observations need an input of rank {}, `{}` is {}",
            kind.rank() + 1,
            file.input_name,
            format_dims(&file.input_dims)
        ));
    }
    if kind == ObsKind::State && file.input_type != ElemType::F32 {
        return Err(format!("state input `{}` must be float32", file.input_name));
    }
    Ok(kind)
}

/// The input shape of a file without metadata, a symbolic batch read as 1.
fn foreign_input_shape(file: &ModelFile) -> std::result::Result<Vec<usize>, String> {
    let mut shape = Vec::with_capacity(file.input_dims.len());
    for (i, d) in file.input_dims.iter().enumerate() {
        match (i, d) {
            (_, Some(d)) => shape.push(*d),
            (0, None) => shape.push(1),
            (i, None) => {
                return Err(format!(
                    "input `{}` {} has a symbolic dimension {i}; only the batch dimension may be symbolic",
                    file.input_name,
                    format_dims(&file.input_dims)
                ))
            }
        }
    }
    Ok(shape)
}

/// Compiles the native program (unless the caller or this CPU rules it out) and builds
/// tract's plan where it is needed: to run the policy, or to check the native program.
fn build_engines(
    file: &ModelFile,
    path: &Path,
    opts: &LoadOptions,
    input_shape: &[usize],
) -> Result<Engines> {
    let graph = file.proto.graph.as_ref().expect("checked by ModelFile");
    let dir = path.parent().and_then(|d| d.to_str());
    let isa = kernels::selected_isa().map_err(|reason| prepare_error(path, reason))?;
    // The native program computes one observation; a call of several runs it on each.
    let mut one_obs = input_shape.to_vec();
    one_obs[0] = 1;
    let native = match opts.engine {
        EngineChoice::Tract => Err("tract engine requested".to_string()),
        _ if input_shape[0] > 1 && file.input_dims.first().copied().flatten().is_some() => Err(
            format!(
                "the native engine computes one observation at a time, and this graph's batch is fixed at {}",
                input_shape[0]
            ),
        ),
        // Measured on the DrQ-v2 actor (runtime/README, "Kernel paths"): the portable
        // kernels are several times slower than tract, so `auto` does not pick them.
        EngineChoice::Auto if isa == Isa::Portable => Err(if Isa::best() == Isa::Portable {
            "this CPU has neither AVX-512 nor AVX2+FMA, and the native engine's portable \
             kernels are slower than tract"
                .to_string()
        } else {
            "D3RQ_RUNTIME_ISA=portable, and the portable kernels are slower than tract \
             (--engine native runs them anyway)"
                .to_string()
        }),
        _ => compile::compile(
            graph,
            dir,
            &file.input_name,
            file.input_type == ElemType::U8,
            &one_obs,
            &file.output_name,
        )
        .map_err(|compile::Unsupported(m)| m),
    };
    if let (EngineChoice::Native, Err(why)) = (opts.engine, &native) {
        return Err(prepare_error(
            path,
            format!("the native engine cannot run this graph: {why}"),
        ));
    }
    let tract = if native.is_err() || opts.verify {
        let parsed = crate::engine::guard_tract("parsing the graph", || {
            tract_onnx::onnx().parse(&file.proto, dir)
        })
        .map_err(|e| prepare_error(path, format!("{e:#}")))?;
        if !parsed.unresolved_inputs.is_empty() {
            return Err(prepare_error(
                path,
                format!("unresolved inputs {:?}", parsed.unresolved_inputs),
            ));
        }
        Some(
            TractEngine::new(parsed.model, file.input_type, input_shape)
                .map_err(|e| prepare_error(path, format!("{e:#}")))?,
        )
    } else {
        None
    };
    Ok(Engines { isa, native, tract })
}

/// The action size the graph computes, checked against what its output and its metadata
/// declare.
fn check_action_dim(
    file: &ModelFile,
    path: &Path,
    signature: &Signature,
    engines: &Engines,
) -> Result<usize> {
    let sig = |what: String| bad_signature(path, what);
    let batch = signature.input_shape[0];
    let action_dim = match &engines.native {
        Ok(prog) => prog.output.1,
        Err(_) => {
            let t = engines.tract.as_ref().expect("built when native failed");
            let fact = t
                .plan()
                .model()
                .output_fact(0)
                .map_err(|e| sig(format!("{e:#}")))?;
            let total: usize = fact
                .shape
                .as_concrete()
                .map(|s| s.iter().product())
                .ok_or_else(|| sig("output shape is not fixed".into()))?;
            if !total.is_multiple_of(batch) {
                return Err(sig(format!(
                    "output `{}` has {total} values for a batch of {batch}",
                    file.output_name
                )));
            }
            total / batch
        }
    };
    if let Some(a) = signature.declared_action {
        if a != action_dim {
            return Err(sig(format!(
                "output `{}` declares {a} actions but computes {action_dim}",
                file.output_name
            )));
        }
    }
    if let Some(meta) = &file.metadata {
        if meta.action_dim() != action_dim {
            return Err(sig(format!(
                "the metadata has {} action bounds but the graph outputs {action_dim} actions",
                meta.action_dim()
            )));
        }
    }
    Ok(action_dim)
}

impl PolicyModel {
    /// Loads, checks and prepares the policy in `path`: its signature, its engines, its
    /// outputs, then (native engine, `verify`) one observation through both engines.
    pub fn load(path: &Path, opts: &LoadOptions) -> Result<Arc<PolicyModel>> {
        Self::prepare(ModelFile::read(path)?, path, opts)
    }

    /// [`PolicyModel::load`] of an ONNX file's bytes already in memory, `name` standing for
    /// its path.
    pub fn load_bytes(bytes: &[u8], name: &Path, opts: &LoadOptions) -> Result<Arc<PolicyModel>> {
        Self::prepare(ModelFile::from_bytes(name, bytes)?, name, opts)
    }

    fn prepare(mut file: ModelFile, path: &Path, opts: &LoadOptions) -> Result<Arc<PolicyModel>> {
        let signature = resolve_signature(&file, path, opts)?;
        let graph = file.proto.graph.as_mut().expect("checked by ModelFile");
        let batch_symbol = crate::batch::bind_batch(graph, &file.input_name, opts.batch)
            .map_err(|what| bad_signature(path, what))?;
        let engines = build_engines(&file, path, opts, &signature.input_shape)?;
        let action_dim = check_action_dim(&file, path, &signature, &engines)?;

        let Engines { isa, native, tract } = engines;
        let (engine, native_unavailable, mut native) = match native {
            Ok(prog) => (EngineKind::Native, None, Some(prog)),
            Err(why) => (EngineKind::Tract, Some(why), None),
        };
        if opts.dense_weights == WeightPrecision::Bf16 {
            match (&mut native, &native_unavailable) {
                (Some(prog), _) => {
                    prog.round_dense_weights_to_bf16();
                }
                (None, why) => {
                    return Err(prepare_error(
                        path,
                        format!(
                            "bf16 dense weights are a mode of the native engine, which does not run this graph ({}); load it with f32 weights",
                            why.as_deref().unwrap_or("tract engine requested")
                        ),
                    ))
                }
            }
        }
        let tract_unoptimised = match (&tract, engine) {
            (Some(t), EngineKind::Tract) => t.unoptimised().map(str::to_string),
            _ => None,
        };
        let info = PolicyInfo {
            path: path.to_path_buf(),
            input_name: file.input_name.clone(),
            output_name: file.output_name.clone(),
            input_type: file.input_type,
            batch: signature.input_shape[0],
            batch_symbol,
            input_shape: signature.input_shape,
            action_dim,
            obs_kind: signature.obs_kind,
            task: signature.task,
            metadata: file.metadata.clone(),
            engine,
            native_unavailable,
            kernels: (engine == EngineKind::Native).then_some(isa),
            dense_weights: if engine == EngineKind::Native {
                opts.dense_weights
            } else {
                WeightPrecision::F32
            },
            tract_unoptimised,
        };
        match (native, tract) {
            (Some(program), tract) => {
                let model = Arc::new(PolicyModel {
                    info,
                    engine: Engine::Native(program),
                });
                if let (Some(tract), true) = (tract, opts.verify) {
                    // tract's plan lives only for the check (no second copy of the weights).
                    let reference = Arc::new(PolicyModel {
                        info: model.info.clone(),
                        engine: Engine::Tract(tract),
                    });
                    model.verify_against(&reference)?;
                }
                Ok(model)
            }
            (None, Some(tract)) => Ok(Arc::new(PolicyModel {
                info,
                engine: Engine::Tract(tract),
            })),
            (None, None) => Err(prepare_error(
                path,
                "neither engine was built for this graph (report this model)".to_string(),
            )),
        }
    }

    /// What the policy is.
    pub fn info(&self) -> &PolicyInfo {
        &self.info
    }

    /// The compiled native program, when the native engine runs this policy.
    pub fn program(&self) -> Option<&Program> {
        match &self.engine {
            Engine::Native(program) => Some(program),
            Engine::Tract(_) => None,
        }
    }

    /// tract's plan, when the tract engine runs this policy.
    pub fn tract(&self) -> Option<&TractEngine> {
        match &self.engine {
            Engine::Tract(tract) => Some(tract),
            Engine::Native(_) => None,
        }
    }

    /// A new policy (its own working memory) sharing this model.
    pub fn policy(self: &Arc<Self>) -> Result<Policy> {
        let batched = self.info.batch > 1;
        let state = match &self.engine {
            Engine::Native(prog) => State::Native {
                bufs: prog.buffers(),
                actions: vec![0.0; if batched { self.info.action_len() } else { 0 }],
            },
            Engine::Tract(t) => State::Tract {
                state: Box::new(
                    t.state()
                        .map_err(|e| RuntimeError::Inference(format!("{e:#}")))?,
                ),
                out: Vec::with_capacity(self.info.action_len()),
            },
        };
        Ok(Policy {
            model: Arc::clone(self),
            state,
            team: None,
            version: 0,
            swap: None,
        })
    }

    /// Runs a deterministic pseudo-random observation through this (native) model and
    /// `reference`, the same graph on tract.
    fn verify_against(self: &Arc<Self>, reference: &Arc<Self>) -> Result<()> {
        let (bytes, floats) = probe_observation(self.info.input_type, self.info.obs_len());
        let obs = match self.info.input_type {
            ElemType::U8 => Obs::U8(&bytes),
            ElemType::F32 => Obs::F32(&floats),
        };
        let native = self.policy()?.act_unchecked(obs)?.to_vec();
        let reference = reference.policy()?.act_unchecked(obs)?.to_vec();
        // Agreement includes agreeing on non-finite values (a NaN model is refused at act).
        match self.info.dense_weights {
            WeightPrecision::F32 if !outputs_agree(&native, &reference) => {
                Err(RuntimeError::Prepare {
                    path: self.info.path.clone(),
                    reason: format!(
                        "the native engine disagrees with tract on a test observation (native {native:?}, tract {reference:?}); load with the tract engine and report this model"
                    ),
                })
            }
            WeightPrecision::Bf16 if !outputs_close(&native, &reference, BF16_TOLERANCE) => {
                Err(RuntimeError::Prepare {
                    path: self.info.path.clone(),
                    reason: format!(
                        "with bf16 dense weights the outputs on a test observation move by more than {BF16_TOLERANCE} from f32 (bf16 {native:?}, tract f32 {reference:?}): this model needs f32 weights"
                    ),
                })
            }
            _ => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shared_parts_are_thread_safe() {
        fn send_sync<T: Send + Sync>() {}
        fn send<T: Send>() {}
        send_sync::<PolicyModel>();
        send_sync::<Arc<PolicyModel>>();
        send::<Policy>();
    }
}
