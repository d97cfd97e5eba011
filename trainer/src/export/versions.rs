//! Policy versions for actors: the learner's weights at one moment as the ONNX that
//! `trainer export` writes for them, so what acts in training is what is deployed. The graph
//! is built on a CPU copy of the policy in the exported form ([`AgentSpec::exported`]), since
//! the learner's own may be on a GPU or in a training layout.

use prost::Message;
use tch::Device;

use crate::agent::{AgentSpec, HostWeights, Policy};
use crate::config::Config;
use crate::env::xml_dir;
use crate::export::{policy_metadata, policy_model, ExportError};
use crate::obs_shape::ObsShape;
use runtime::PolicyMetadata;

/// Exports each policy version of one run.
pub struct PolicyVersions {
    policy: Policy,
    metadata: PolicyMetadata,
}

impl PolicyVersions {
    /// For a run of `config` with observations `obs` (the action bounds from its task).
    pub fn new(config: &Config, obs: ObsShape) -> Result<PolicyVersions, ExportError> {
        let task = dmc::suite::get(&config.task).and_then(|def| dmc::Env::new(def, &xml_dir()))?;
        let bounds = task.action_spec();
        let spec = AgentSpec::from_config(config, obs, bounds.minimum.len()).exported();
        Ok(PolicyVersions {
            policy: Policy::new(spec, Device::Cpu),
            metadata: policy_metadata(config, obs, bounds, 0, None),
        })
    }

    /// The ONNX of `weights`, trained for `frames` frames.
    pub fn onnx(&mut self, weights: &HostWeights, frames: u64) -> Result<Vec<u8>, ExportError> {
        self.policy.load_host_weights(weights)?;
        self.metadata.frames_trained = frames;
        Ok(policy_model(&self.policy, &self.metadata)?.encode_to_vec())
    }
}
