//! The ONNX contract between d3rq's exporter and its runtime, defined once.
//!
//! A d3rq policy file is an ONNX model (opset [`OPSET`]) with
//!
//! * one input named [`INPUT_NAME`]: `u8[1, C, H, W]` for pixel policies (C = 3 · frame stack,
//!   the raw camera bytes; the `/255 − 0.5` normalisation, see [`normalize_pixel`], is inside
//!   the graph) or `f32[1, S]` for state policies;
//! * one output named [`OUTPUT_NAME`]: `f32[1, A]`, the action in `[-1, 1]`;
//! * metadata properties (`metadata_props`) under the keys in [`keys`], described by
//!   [`PolicyMetadata`]: the task, the observation kind and shape, frame stack, action repeat,
//!   action bounds, frames trained, last evaluation return and the project version.
//!
//! The exporter builds its graph and its `metadata_props` from this module
//! ([`PolicyMetadata::to_properties`]); the runtime reads them back with
//! [`PolicyMetadata::from_properties`], so the two can never disagree on a name or a format.
//! Values are plain UTF-8 text: integers in decimal, reals in Rust's shortest round-trip form,
//! lists comma-separated (`9,84,84`), so `to_properties` then `from_properties` gives back
//! exactly the same values.

use std::fmt;
use std::str::FromStr;

/// ONNX operator set the exporter writes.
pub const OPSET: i64 = 17;

/// ONNX IR version the exporter writes (the one that goes with opset 17).
pub const IR_VERSION: i64 = 8;

/// Name of the policy's single input.
pub const INPUT_NAME: &str = "obs";

/// Name of the policy's single output.
pub const OUTPUT_NAME: &str = "action";

/// Version of this contract, stored under [`keys::CONTRACT`]. Bumped when a key or a format
/// changes, so a runtime can tell an old file from a malformed one.
pub const CONTRACT_VERSION: u32 = 1;

/// The project version written under [`keys::VERSION`] by this build.
pub const PROJECT_VERSION: &str = env!("CARGO_PKG_VERSION");

/// Divisor of the in-graph pixel normalisation: `x / PIXEL_DIVISOR − PIXEL_SHIFT`.
pub const PIXEL_DIVISOR: f32 = 255.0;

/// Shift of the in-graph pixel normalisation: `x / PIXEL_DIVISOR − PIXEL_SHIFT`.
pub const PIXEL_SHIFT: f32 = 0.5;

/// Channels per camera frame in a pixel observation (RGB).
pub const CHANNELS_PER_FRAME: usize = 3;

/// What the graph computes from one raw pixel byte before the encoder sees it.
///
/// The exporter must emit exactly this (a `Div` by [`PIXEL_DIVISOR`] then a `Sub` of
/// [`PIXEL_SHIFT`], in f32), and the trainer must feed its network the same values.
pub fn normalize_pixel(x: u8) -> f32 {
    f32::from(x) / PIXEL_DIVISOR - PIXEL_SHIFT
}

/// Metadata property keys (`ModelProto.metadata_props`).
pub mod keys {
    /// Contract version, [`super::CONTRACT_VERSION`].
    pub const CONTRACT: &str = "d3rq.contract";
    /// Task name, e.g. `cartpole_swingup` (the `dmc` crate's name for it).
    pub const TASK: &str = "d3rq.task";
    /// Observation kind: `pixels` or `state` ([`super::ObsKind`]).
    pub const OBS_KIND: &str = "d3rq.obs_kind";
    /// Observation shape without the batch dimension, comma-separated: `9,84,84` or `5`.
    pub const OBS_SHAPE: &str = "d3rq.obs_shape";
    /// Number of stacked frames in a pixel observation (1 for state policies).
    pub const FRAME_STACK: &str = "d3rq.frame_stack";
    /// Environment steps per policy decision (the action is repeated that many times).
    pub const ACTION_REPEAT: &str = "d3rq.action_repeat";
    /// Lower action bounds of the task, one per action dimension, comma-separated.
    pub const ACTION_LOW: &str = "d3rq.action_low";
    /// Upper action bounds of the task, one per action dimension, comma-separated.
    pub const ACTION_HIGH: &str = "d3rq.action_high";
    /// Environment frames (steps × action repeat) the policy was trained for.
    pub const FRAMES_TRAINED: &str = "d3rq.frames_trained";
    /// Mean episode return of the last evaluation before export; absent if none ran.
    pub const LAST_EVAL_RETURN: &str = "d3rq.last_eval_return";
    /// Version of the d3rq build that exported the file.
    pub const VERSION: &str = "d3rq.version";

    /// Prefix shared by every key: a file with no key under it carries no d3rq metadata.
    pub const PREFIX: &str = "d3rq.";

    /// Every key [`super::PolicyMetadata::from_properties`] requires.
    pub const REQUIRED: [&str; 10] = [
        CONTRACT,
        TASK,
        OBS_KIND,
        OBS_SHAPE,
        FRAME_STACK,
        ACTION_REPEAT,
        ACTION_LOW,
        ACTION_HIGH,
        FRAMES_TRAINED,
        VERSION,
    ];
}

/// A metadata value that is missing or cannot be read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ContractError {
    /// The file has d3rq metadata but not this key.
    #[error("metadata property `{key}` is missing (the file has other d3rq.* properties, so it was exported by d3rq but is incomplete; re-export it)")]
    Missing {
        /// The key.
        key: &'static str,
    },
    /// The value under a key does not parse.
    #[error("metadata property `{key}` = {value:?} is malformed: expected {expected}")]
    Malformed {
        /// The key.
        key: &'static str,
        /// The value found.
        value: String,
        /// What a valid value looks like.
        expected: &'static str,
    },
    /// The values parse but contradict one another or the contract.
    #[error("metadata is inconsistent: {0}")]
    Inconsistent(String),
    /// The file was written under a contract version this runtime does not know.
    #[error("metadata contract version {found} is not supported (this runtime reads version {CONTRACT_VERSION}); export the policy again with this d3rq version")]
    UnsupportedVersion {
        /// The version found.
        found: u32,
    },
}

/// The kind of observation a policy consumes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ObsKind {
    /// Stacked RGB camera frames, `u8[1, 3·frame_stack, H, W]`.
    Pixels,
    /// Proprioceptive state vector, `f32[1, S]`.
    State,
}

impl ObsKind {
    /// The text stored under [`keys::OBS_KIND`].
    pub fn as_str(self) -> &'static str {
        match self {
            ObsKind::Pixels => "pixels",
            ObsKind::State => "state",
        }
    }

    /// Rank of the observation without the batch dimension (3 for pixels, 1 for state).
    pub fn rank(self) -> usize {
        match self {
            ObsKind::Pixels => 3,
            ObsKind::State => 1,
        }
    }

    /// Element type of the contract's input for this kind.
    pub fn input_dtype(self) -> ElemType {
        match self {
            ObsKind::Pixels => ElemType::U8,
            ObsKind::State => ElemType::F32,
        }
    }
}

impl fmt::Display for ObsKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for ObsKind {
    type Err = ContractError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "pixels" => Ok(ObsKind::Pixels),
            "state" => Ok(ObsKind::State),
            other => Err(ContractError::Malformed {
                key: keys::OBS_KIND,
                value: other.to_string(),
                expected: "`pixels` or `state`",
            }),
        }
    }
}

/// Element type of a policy input, as far as the contract is concerned.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ElemType {
    /// Raw bytes (pixel policies).
    U8,
    /// 32-bit floats (state policies, and foreign pixel models that take floats).
    F32,
}

impl fmt::Display for ElemType {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            ElemType::U8 => "u8",
            ElemType::F32 => "f32",
        })
    }
}

/// Everything a d3rq policy file says about itself in its metadata.
#[derive(Debug, Clone, PartialEq)]
pub struct PolicyMetadata {
    /// Task the policy was trained on, e.g. `cartpole_swingup`.
    pub task: String,
    /// Observation kind.
    pub obs_kind: ObsKind,
    /// Observation shape without the batch dimension: `[3·frame_stack, H, W]` or `[S]`.
    pub obs_shape: Vec<usize>,
    /// Stacked frames per pixel observation (1 for state policies).
    pub frame_stack: u32,
    /// Environment steps per policy decision.
    pub action_repeat: u32,
    /// Task's lower action bounds (the policy outputs `[-1, 1]`; these say what that maps to).
    pub action_low: Vec<f32>,
    /// Task's upper action bounds.
    pub action_high: Vec<f32>,
    /// Environment frames the policy was trained for.
    pub frames_trained: u64,
    /// Mean return of the last evaluation before export, if one ran.
    pub last_eval_return: Option<f64>,
    /// d3rq version that exported the file ([`PROJECT_VERSION`] when this build writes it).
    pub version: String,
}

impl PolicyMetadata {
    /// Number of action dimensions (the output's `A`).
    pub fn action_dim(&self) -> usize {
        self.action_low.len()
    }

    /// The contract's input shape including the batch dimension: `[1, ..obs_shape]`.
    pub fn input_shape(&self) -> Vec<usize> {
        std::iter::once(1)
            .chain(self.obs_shape.iter().copied())
            .collect()
    }

    /// The contract's output shape including the batch dimension: `[1, A]`.
    pub fn output_shape(&self) -> Vec<usize> {
        vec![1, self.action_dim()]
    }

    /// Checks that the values agree with one another and with the contract.
    pub fn validate(&self) -> Result<(), ContractError> {
        let bad = |m: String| Err(ContractError::Inconsistent(m));
        if self.task.is_empty() {
            return bad(format!("`{}` is empty", keys::TASK));
        }
        if self.obs_shape.len() != self.obs_kind.rank() {
            return bad(format!(
                "{} observations have rank {} but `{}` is {:?}",
                self.obs_kind,
                self.obs_kind.rank(),
                keys::OBS_SHAPE,
                self.obs_shape
            ));
        }
        if self.obs_shape.contains(&0) {
            return bad(format!(
                "`{}` {:?} has a zero dimension",
                keys::OBS_SHAPE,
                self.obs_shape
            ));
        }
        if self.frame_stack == 0 || self.action_repeat == 0 {
            return bad(format!(
                "`{}` and `{}` must be at least 1 (found {} and {})",
                keys::FRAME_STACK,
                keys::ACTION_REPEAT,
                self.frame_stack,
                self.action_repeat
            ));
        }
        if self.obs_kind == ObsKind::Pixels
            && self.obs_shape[0] != CHANNELS_PER_FRAME * self.frame_stack as usize
        {
            return bad(format!(
                "pixel observations have {} channels but frame stack {} means {}",
                self.obs_shape[0],
                self.frame_stack,
                CHANNELS_PER_FRAME * self.frame_stack as usize
            ));
        }
        if self.action_low.is_empty() || self.action_low.len() != self.action_high.len() {
            return bad(format!(
                "`{}` has {} values and `{}` has {}; both need one per action dimension",
                keys::ACTION_LOW,
                self.action_low.len(),
                keys::ACTION_HIGH,
                self.action_high.len()
            ));
        }
        for (i, (lo, hi)) in self.action_low.iter().zip(&self.action_high).enumerate() {
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return bad(format!(
                    "action bound {i} is [{lo}, {hi}]; it must be finite with low < high"
                ));
            }
        }
        Ok(())
    }

    /// The metadata as `(key, value)` pairs for `ModelProto.metadata_props`, in a fixed order.
    pub fn to_properties(&self) -> Vec<(String, String)> {
        let mut props = vec![
            (keys::CONTRACT, CONTRACT_VERSION.to_string()),
            (keys::TASK, self.task.clone()),
            (keys::OBS_KIND, self.obs_kind.as_str().to_string()),
            (keys::OBS_SHAPE, format_list(&self.obs_shape)),
            (keys::FRAME_STACK, self.frame_stack.to_string()),
            (keys::ACTION_REPEAT, self.action_repeat.to_string()),
            (keys::ACTION_LOW, format_list(&self.action_low)),
            (keys::ACTION_HIGH, format_list(&self.action_high)),
            (keys::FRAMES_TRAINED, self.frames_trained.to_string()),
            (keys::VERSION, self.version.clone()),
        ];
        if let Some(r) = self.last_eval_return {
            props.push((keys::LAST_EVAL_RETURN, r.to_string()));
        }
        props.into_iter().map(|(k, v)| (k.to_string(), v)).collect()
    }

    /// Reads the metadata back from `(key, value)` pairs (keys not under [`keys::PREFIX`] are
    /// ignored).
    ///
    /// Returns `Ok(None)` when no key is under the prefix (a file d3rq did not export), an
    /// error when some are but one is missing, malformed or inconsistent.
    pub fn from_properties<'a, I>(props: I) -> Result<Option<Self>, ContractError>
    where
        I: IntoIterator<Item = (&'a str, &'a str)>,
    {
        let ours: Vec<(&str, &str)> = props
            .into_iter()
            .filter(|(k, _)| k.starts_with(keys::PREFIX))
            .collect();
        if ours.is_empty() {
            return Ok(None);
        }
        let get = |key: &'static str| -> Result<&str, ContractError> {
            ours.iter()
                .find(|(k, _)| *k == key)
                .map(|(_, v)| *v)
                .ok_or(ContractError::Missing { key })
        };
        let contract: u32 = parse_scalar(keys::CONTRACT, get(keys::CONTRACT)?, "an integer")?;
        if contract != CONTRACT_VERSION {
            return Err(ContractError::UnsupportedVersion { found: contract });
        }
        let last_eval_return = match ours.iter().find(|(k, _)| *k == keys::LAST_EVAL_RETURN) {
            Some((_, v)) => Some(parse_scalar(keys::LAST_EVAL_RETURN, v, "a real number")?),
            None => None,
        };
        let meta = PolicyMetadata {
            task: get(keys::TASK)?.to_string(),
            obs_kind: get(keys::OBS_KIND)?.parse()?,
            obs_shape: parse_list(
                keys::OBS_SHAPE,
                get(keys::OBS_SHAPE)?,
                "comma-separated sizes, e.g. `9,84,84`",
            )?,
            frame_stack: parse_scalar(
                keys::FRAME_STACK,
                get(keys::FRAME_STACK)?,
                "a positive integer",
            )?,
            action_repeat: parse_scalar(
                keys::ACTION_REPEAT,
                get(keys::ACTION_REPEAT)?,
                "a positive integer",
            )?,
            action_low: parse_list(
                keys::ACTION_LOW,
                get(keys::ACTION_LOW)?,
                "comma-separated reals, e.g. `-1,-1`",
            )?,
            action_high: parse_list(
                keys::ACTION_HIGH,
                get(keys::ACTION_HIGH)?,
                "comma-separated reals, e.g. `1,1`",
            )?,
            frames_trained: parse_scalar(
                keys::FRAMES_TRAINED,
                get(keys::FRAMES_TRAINED)?,
                "a non-negative integer",
            )?,
            last_eval_return,
            version: get(keys::VERSION)?.to_string(),
        };
        meta.validate()?;
        Ok(Some(meta))
    }
}

/// Formats a list the way the contract stores it: `a,b,c` (shortest round-trip form).
pub fn format_list<T: fmt::Display>(values: &[T]) -> String {
    values
        .iter()
        .map(|v| v.to_string())
        .collect::<Vec<_>>()
        .join(",")
}

/// Parses a contract list (`a,b,c`; spaces around items are tolerated) for `key`.
pub fn parse_list<T: FromStr>(
    key: &'static str,
    value: &str,
    expected: &'static str,
) -> Result<Vec<T>, ContractError> {
    let malformed = || ContractError::Malformed {
        key,
        value: value.to_string(),
        expected,
    };
    if value.trim().is_empty() {
        return Err(malformed());
    }
    value
        .split(',')
        .map(|item| item.trim().parse().map_err(|_| malformed()))
        .collect()
}

fn parse_scalar<T: FromStr>(
    key: &'static str,
    value: &str,
    expected: &'static str,
) -> Result<T, ContractError> {
    value.trim().parse().map_err(|_| ContractError::Malformed {
        key,
        value: value.to_string(),
        expected,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pixels() -> PolicyMetadata {
        PolicyMetadata {
            task: "walker_walk".into(),
            obs_kind: ObsKind::Pixels,
            obs_shape: vec![9, 84, 84],
            frame_stack: 3,
            action_repeat: 2,
            action_low: vec![-1.0; 6],
            action_high: vec![1.0; 6],
            frames_trained: 1_000_000,
            last_eval_return: Some(912.25),
            version: PROJECT_VERSION.into(),
        }
    }

    fn as_refs(props: &[(String, String)]) -> Vec<(&str, &str)> {
        props
            .iter()
            .map(|(k, v)| (k.as_str(), v.as_str()))
            .collect()
    }

    #[test]
    fn properties_round_trip_exactly() {
        let mut m = pixels();
        m.action_low = vec![-0.1, -1.0 / 3.0, -2.5e-7, -1.0, -1.0, -1.0];
        m.last_eval_return = Some(std::f64::consts::PI);
        let props = m.to_properties();
        let back = PolicyMetadata::from_properties(as_refs(&props))
            .unwrap()
            .unwrap();
        assert_eq!(back, m);
    }

    #[test]
    fn no_eval_return_round_trips_as_none() {
        let mut m = pixels();
        m.last_eval_return = None;
        let props = m.to_properties();
        assert!(props.iter().all(|(k, _)| k != keys::LAST_EVAL_RETURN));
        let back = PolicyMetadata::from_properties(as_refs(&props))
            .unwrap()
            .unwrap();
        assert_eq!(back.last_eval_return, None);
    }

    #[test]
    fn every_required_key_is_written() {
        let props = pixels().to_properties();
        for key in keys::REQUIRED {
            assert!(props.iter().any(|(k, _)| k == key), "{key} not written");
        }
    }

    #[test]
    fn foreign_properties_mean_no_metadata() {
        let props = [("author", "someone"), ("onnx.producer", "x")];
        assert_eq!(PolicyMetadata::from_properties(props).unwrap(), None);
    }

    #[test]
    fn a_missing_key_is_named() {
        let props: Vec<_> = pixels()
            .to_properties()
            .into_iter()
            .filter(|(k, _)| k != keys::TASK)
            .collect();
        let err = PolicyMetadata::from_properties(as_refs(&props)).unwrap_err();
        assert_eq!(err, ContractError::Missing { key: keys::TASK });
        assert!(err.to_string().contains("d3rq.task"));
    }

    #[test]
    fn a_malformed_value_is_named_with_its_value() {
        let mut props = pixels().to_properties();
        props
            .iter_mut()
            .find(|(k, _)| k == keys::OBS_SHAPE)
            .unwrap()
            .1 = "9x84x84".into();
        let err = PolicyMetadata::from_properties(as_refs(&props)).unwrap_err();
        let text = err.to_string();
        assert!(
            text.contains("d3rq.obs_shape") && text.contains("9x84x84"),
            "{text}"
        );
    }

    #[test]
    fn an_unknown_obs_kind_is_refused() {
        let mut props = pixels().to_properties();
        props
            .iter_mut()
            .find(|(k, _)| k == keys::OBS_KIND)
            .unwrap()
            .1 = "depth".into();
        let err = PolicyMetadata::from_properties(as_refs(&props)).unwrap_err();
        assert!(matches!(
            err,
            ContractError::Malformed {
                key: keys::OBS_KIND,
                ..
            }
        ));
    }

    #[test]
    fn a_newer_contract_is_refused_by_version() {
        let mut props = pixels().to_properties();
        props
            .iter_mut()
            .find(|(k, _)| k == keys::CONTRACT)
            .unwrap()
            .1 = "2".into();
        let err = PolicyMetadata::from_properties(as_refs(&props)).unwrap_err();
        assert_eq!(err, ContractError::UnsupportedVersion { found: 2 });
    }

    #[test]
    fn inconsistent_values_are_refused() {
        let mut m = pixels();
        m.frame_stack = 2;
        assert!(matches!(m.validate(), Err(ContractError::Inconsistent(_))));

        let mut m = pixels();
        m.action_high.pop();
        assert!(matches!(m.validate(), Err(ContractError::Inconsistent(_))));

        let mut m = pixels();
        m.action_low[0] = 2.0;
        assert!(matches!(m.validate(), Err(ContractError::Inconsistent(_))));

        let mut m = pixels();
        m.obs_shape = vec![9, 84];
        assert!(matches!(m.validate(), Err(ContractError::Inconsistent(_))));

        let mut m = pixels();
        m.obs_kind = ObsKind::State;
        assert!(matches!(m.validate(), Err(ContractError::Inconsistent(_))));
    }

    #[test]
    fn state_metadata_is_valid_with_rank_one() {
        let m = PolicyMetadata {
            task: "cartpole_swingup".into(),
            obs_kind: ObsKind::State,
            obs_shape: vec![5],
            frame_stack: 1,
            action_repeat: 8,
            action_low: vec![-1.0],
            action_high: vec![1.0],
            frames_trained: 100_000,
            last_eval_return: None,
            version: "0.1.0".into(),
        };
        m.validate().unwrap();
        assert_eq!(m.input_shape(), vec![1, 5]);
        assert_eq!(m.output_shape(), vec![1, 1]);
        assert_eq!(m.obs_kind.input_dtype(), ElemType::F32);
    }

    #[test]
    fn pixel_normalisation_spans_minus_half_to_half() {
        assert_eq!(normalize_pixel(0), -0.5);
        assert_eq!(normalize_pixel(255), 0.5);
        assert!((normalize_pixel(128) - (128.0 / 255.0 - 0.5)).abs() < 1e-7);
    }

    #[test]
    fn lists_parse_with_spaces_and_refuse_empty() {
        assert_eq!(
            parse_list::<usize>(keys::OBS_SHAPE, "9, 84 ,84", "x").unwrap(),
            vec![9, 84, 84]
        );
        assert!(parse_list::<usize>(keys::OBS_SHAPE, "", "x").is_err());
        assert!(parse_list::<usize>(keys::OBS_SHAPE, "9,,84", "x").is_err());
    }
}
