//! Why the actor stopped.

/// Why the actor stopped (each names what failed and, where there is one, the way out).
#[derive(Debug, thiserror::Error)]
pub enum ActorError {
    /// The broker: unreachable, refused, no run, a run this build cannot join, learner gone.
    #[error(transparent)]
    Broker(#[from] broker::BrokerError),
    /// The task's environment could not be built.
    #[error(transparent)]
    Env(#[from] acting::env::EnvError),
    /// Acting failed: the environment, or the policy on an observation.
    #[error(transparent)]
    Act(#[from] acting::ActError),
    /// A published policy version did not load in the runtime.
    #[error("the learner's policy did not load: {0}")]
    Policy(#[from] runtime::RuntimeError),
}
