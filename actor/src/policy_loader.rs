//! Policy versions onto the runtime: each published version's ONNX loaded on the native
//! engine.

use crate::error::ActorError;

/// Loads each published version's ONNX on the runtime's native engine, checked against tract
/// for the first version only (every version is the same graph with other weights).
pub(crate) struct PolicyLoader {
    task: String,
    checked: bool,
}

impl PolicyLoader {
    /// A loader for policies of `task`; the first version it loads is checked against tract.
    pub(crate) fn new(task: String) -> PolicyLoader {
        PolicyLoader {
            task,
            checked: false,
        }
    }

    /// Version `version`'s ONNX `onnx` as a runtime policy.
    pub(crate) fn load(
        &mut self,
        version: u64,
        onnx: &[u8],
    ) -> Result<runtime::Policy, ActorError> {
        let opts = runtime::LoadOptions {
            verify: !self.checked,
            ..runtime::LoadOptions::for_task(self.task.clone())
        };
        let policy = runtime::Policy::load_bytes(onnx, format!("policy version {version}"), &opts)?;
        self.checked = true;
        Ok(policy)
    }
}
