//! New policy versions for a running control loop. A [`PolicyUpdater`] (any thread) checks a
//! new version's contract against the running policy's, warms it up and leaves it in a
//! one-slot mailbox; the control thread's [`Policy::act`] takes it at its start — the tick
//! boundary — with two atomic operations and two moves: no allocation, lock or system call
//! on the tick. The version it replaced goes back through a second slot to be freed off the
//! control thread, by the updater's next offer or [`PolicyUpdater::collect`].
//!
//! Ownership: a version is a `Box<Offered>`; whoever swaps a pointer out of a slot owns what
//! it got. Only the control thread puts a version into `retired`, and only when it saw that
//! slot empty (updaters only ever empty it), so it never overwrites one still to be freed.

use std::sync::atomic::{AtomicPtr, AtomicU64, Ordering};
use std::sync::{Arc, Weak};

use super::{Policy, PolicyInfo, PolicyModel, State};
use crate::contract::{ElemType, ObsKind};
use crate::error::{Result, RuntimeError};

/// One policy version on its way into (or out of) a running [`Policy`].
pub(crate) struct Offered {
    pub(crate) model: Arc<PolicyModel>,
    pub(crate) state: State,
    pub(crate) version: u64,
}

/// What a version must keep of the running policy's contract to replace it.
#[derive(Debug, Clone, PartialEq)]
struct Contract {
    input_type: ElemType,
    input_shape: Vec<usize>,
    action_dim: usize,
    obs_kind: ObsKind,
    task: Option<String>,
    frame_stack: Option<u32>,
    action_repeat: Option<u32>,
    /// The task's action bounds the policy's [-1, 1] maps to, from its metadata.
    action_bounds: Option<(Vec<f32>, Vec<f32>)>,
}

impl Contract {
    fn of(info: &PolicyInfo) -> Contract {
        Contract {
            input_type: info.input_type,
            input_shape: info.input_shape.clone(),
            action_dim: info.action_dim,
            obs_kind: info.obs_kind,
            task: info.task.clone(),
            frame_stack: info.metadata.as_ref().map(|m| m.frame_stack),
            action_repeat: info.metadata.as_ref().map(|m| m.action_repeat),
            action_bounds: info
                .metadata
                .as_ref()
                .map(|m| (m.action_low.clone(), m.action_high.clone())),
        }
    }

    /// Each way `new` differs from the running contract, or `None` when it may replace it.
    fn differences(&self, new: &Contract) -> Option<String> {
        let mut diff = Vec::new();
        if (self.input_type, &self.input_shape) != (new.input_type, &new.input_shape) {
            diff.push(format!(
                "its input is {}{:?}, the running policy's {}{:?}",
                new.input_type, new.input_shape, self.input_type, self.input_shape
            ));
        }
        if self.action_dim != new.action_dim {
            diff.push(format!(
                "it outputs {} action values, the running policy {}",
                new.action_dim, self.action_dim
            ));
        }
        if self.obs_kind != new.obs_kind {
            diff.push(format!(
                "it takes {} observations, the running policy {}",
                new.obs_kind, self.obs_kind
            ));
        }
        if let (Some(a), Some(b)) = (&self.task, &new.task) {
            if a != b {
                diff.push(format!("it is for task {b}, the running policy for {a}"));
            }
        }
        for (what, running, offered) in [
            ("frame stack", self.frame_stack, new.frame_stack),
            ("action repeat", self.action_repeat, new.action_repeat),
        ] {
            if let (Some(a), Some(b)) = (running, offered) {
                if a != b {
                    diff.push(format!("its {what} is {b}, the running policy's {a}"));
                }
            }
        }
        if let (Some(a), Some(b)) = (&self.action_bounds, &new.action_bounds) {
            if a != b {
                diff.push(format!(
                    "its action bounds are {:?}..{:?}, the running policy's {:?}..{:?}",
                    b.0, b.1, a.0, a.1
                ));
            }
        }
        (!diff.is_empty()).then(|| diff.join("; "))
    }
}

/// The running policy's end of its mailbox: the mailbox, and the token whose weak twin tells
/// the updaters whether the policy is still there.
pub(crate) struct PolicySide {
    pub(crate) mailbox: Arc<Mailbox>,
    _alive: Arc<()>,
}

/// The two slots between the updaters and the control thread.
pub(crate) struct Mailbox {
    /// The newest version offered and not yet taken.
    pending: AtomicPtr<Offered>,
    /// The version the control thread replaced, to be freed by an updater.
    retired: AtomicPtr<Offered>,
    /// The version the control thread runs.
    running: AtomicU64,
    contract: Contract,
    /// Dead once the running policy is dropped.
    policy: Weak<()>,
}

// Offered holds a `State`, which is `Send` (a `Policy` is); the slots hand it between threads.
const _: () = {
    const fn send<T: Send>() {}
    send::<Policy>();
};

/// Frees the version a slot held, if any.
fn free(slot: &AtomicPtr<Offered>) {
    let p = slot.swap(std::ptr::null_mut(), Ordering::AcqRel);
    if !p.is_null() {
        // SAFETY: every non-null pointer in a slot came from `Box::into_raw`, and the swap
        // gave this thread sole ownership of it.
        drop(unsafe { Box::from_raw(p) });
    }
}

impl Drop for Mailbox {
    fn drop(&mut self) {
        free(&self.pending);
        free(&self.retired);
    }
}

impl Mailbox {
    /// The control thread's side: the offered version, if one is waiting and the previous
    /// replaced one has been freed. No allocation, lock or system call.
    pub(crate) fn take(&self) -> Option<Box<Offered>> {
        if !self.retired.load(Ordering::Acquire).is_null() {
            return None;
        }
        let p = self.pending.swap(std::ptr::null_mut(), Ordering::AcqRel);
        // SAFETY: as in `free`: from `Box::into_raw`, now owned by this thread alone.
        (!p.is_null()).then(|| unsafe { Box::from_raw(p) })
    }

    /// Says which version the running policy is.
    pub(crate) fn set_running(&self, version: u64) {
        self.running.store(version, Ordering::Release);
    }

    /// The control thread's side: hands back the version `take`'s replaced, and says which
    /// version now runs.
    pub(crate) fn retire(&self, old: Box<Offered>, running: u64) {
        self.set_running(running);
        // `take` saw this slot empty and only this thread fills it: nothing is overwritten.
        self.retired.store(Box::into_raw(old), Ordering::Release);
    }
}

/// Offers new versions to one running [`Policy`] from any thread ([`Policy::updater`]).
/// Several updaters of one policy may offer at once: the newest offer wins, an offer the
/// loop never took is freed by the offer that replaced it.
#[derive(Clone)]
pub struct PolicyUpdater {
    mailbox: Arc<Mailbox>,
}

impl std::fmt::Debug for PolicyUpdater {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PolicyUpdater")
            .field("running", &self.running_version())
            .finish_non_exhaustive()
    }
}

impl PolicyUpdater {
    /// A mailbox for the policy `running` is (running `version`), its first updater and the
    /// policy's end of it.
    pub(crate) fn new(running: &PolicyInfo, version: u64) -> (PolicyUpdater, PolicySide) {
        let alive = Arc::new(());
        let mailbox = Arc::new(Mailbox {
            pending: AtomicPtr::new(std::ptr::null_mut()),
            retired: AtomicPtr::new(std::ptr::null_mut()),
            running: AtomicU64::new(version),
            contract: Contract::of(running),
            policy: Arc::downgrade(&alive),
        });
        (
            PolicyUpdater {
                mailbox: Arc::clone(&mailbox),
            },
            PolicySide {
                mailbox,
                _alive: alive,
            },
        )
    }

    pub(crate) fn of(mailbox: &Arc<Mailbox>) -> PolicyUpdater {
        PolicyUpdater {
            mailbox: Arc::clone(mailbox),
        }
    }

    /// Offers `policy` as version `version`: the running policy takes it at its next
    /// [`Policy::act`]. Refused, with the reason, when its contract differs from the running
    /// policy's (input type or shape, action dimensions, observation kind, task, frame stack,
    /// action repeat, action bounds), when its first action on a zero observation fails, or when the policy
    /// it was for is gone; the running policy then goes on with the version it has. The
    /// offered policy's first action is computed here, so its first tick does nothing for
    /// the first time; its own intra-op threads, if any, are not used (the running policy
    /// keeps its own).
    pub fn offer(&self, mut policy: Policy, version: u64) -> Result<()> {
        let refuse = |reason: String| RuntimeError::VersionRefused { version, reason };
        if self.mailbox.policy.strong_count() == 0 {
            return Err(refuse("the policy it was offered to is gone".into()));
        }
        if let Some(diff) = self
            .mailbox
            .contract
            .differences(&Contract::of(policy.info()))
        {
            return Err(refuse(diff));
        }
        let len = policy.info().obs_len();
        let first = match policy.info().input_type {
            ElemType::U8 => policy.act(&vec![0u8; len]).map(|_| ()),
            ElemType::F32 => policy.act(&vec![0.0f32; len]).map(|_| ()),
        };
        first.map_err(|e| refuse(format!("its action on a zero observation failed: {e}")))?;
        self.collect();
        let offered = Box::new(policy.into_offered(version));
        let replaced = self
            .mailbox
            .pending
            .swap(Box::into_raw(offered), Ordering::AcqRel);
        if !replaced.is_null() {
            // SAFETY: as in `free`: an earlier offer the loop never took, now owned here.
            drop(unsafe { Box::from_raw(replaced) });
        }
        Ok(())
    }

    /// Frees the version the running policy last replaced, if it has not been freed yet (each
    /// offer does this first; a loader that offers rarely may call it sooner).
    pub fn collect(&self) {
        free(&self.mailbox.retired);
    }

    /// The version the running policy acts with (the one given to [`Policy::updater`] until
    /// it takes an offered one).
    pub fn running_version(&self) -> u64 {
        self.mailbox.running.load(Ordering::Acquire)
    }

    /// Whether an offered version waits for the running policy's next action.
    pub fn is_pending(&self) -> bool {
        !self.mailbox.pending.load(Ordering::Acquire).is_null()
    }
}
