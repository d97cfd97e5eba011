//! The shape of one observation, the one type the agent, the replay, its saved file, the actors
//! and the broker's wire all use: a stack of RGB frames, or a state vector.

use serde::{Deserialize, Serialize};

/// Channels of one RGB frame.
pub const FRAME_CHANNELS: usize = runtime::contract::CHANNELS_PER_FRAME;

/// What one agent observation is. Serialised externally tagged
/// (`{"Pixels": {"stack": 3, "height": 84, "width": 84}}`), as saved replays and the broker's
/// episode headers spell it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ObsShape {
    /// `u8[3 · stack, height, width]`: the last `stack` RGB frames, oldest first.
    Pixels {
        /// Frames per stack.
        stack: usize,
        /// Frame height.
        height: usize,
        /// Frame width.
        width: usize,
    },
    /// `f32[dim]`.
    State {
        /// Vector length.
        dim: usize,
    },
}

impl ObsShape {
    /// Values of one stored observation: one frame, or one state vector.
    pub fn frame_len(&self) -> usize {
        match *self {
            ObsShape::Pixels { height, width, .. } => FRAME_CHANNELS * height * width,
            ObsShape::State { dim } => dim,
        }
    }

    /// Values of one agent observation: a whole stack, or one state vector.
    pub fn obs_len(&self) -> usize {
        match *self {
            ObsShape::Pixels { stack, .. } => stack * self.frame_len(),
            ObsShape::State { dim } => dim,
        }
    }

    /// Observations before the current one that its stack needs.
    pub fn history(&self) -> usize {
        match *self {
            ObsShape::Pixels { stack, .. } => stack.saturating_sub(1),
            ObsShape::State { .. } => 0,
        }
    }

    /// The observation's dimensions: `[3 · stack, height, width]` or `[dim]`.
    pub fn dims(&self) -> Vec<usize> {
        match *self {
            ObsShape::Pixels {
                stack,
                height,
                width,
            } => vec![FRAME_CHANNELS * stack, height, width],
            ObsShape::State { dim } => vec![dim],
        }
    }

    /// The shape of a batch of `b` observations, as tensors take it.
    pub fn batch_shape(&self, b: i64) -> Vec<i64> {
        std::iter::once(b)
            .chain(self.dims().into_iter().map(|d| d as i64))
            .collect()
    }

    /// The observation as the runtime's contract describes it (the exported file's metadata):
    /// kind, shape without the batch dimension, and frames stacked.
    pub fn contract_form(&self) -> (runtime::ObsKind, Vec<usize>, u32) {
        match *self {
            ObsShape::Pixels { stack, .. } => (runtime::ObsKind::Pixels, self.dims(), stack as u32),
            ObsShape::State { .. } => (runtime::ObsKind::State, self.dims(), 1),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const PIX: ObsShape = ObsShape::Pixels {
        stack: 3,
        height: 84,
        width: 84,
    };

    #[test]
    fn sizes_of_a_frame_stack_and_a_state_vector() {
        assert_eq!(PIX.frame_len(), 3 * 84 * 84);
        assert_eq!(PIX.obs_len(), 9 * 84 * 84);
        assert_eq!(PIX.history(), 2);
        assert_eq!(PIX.batch_shape(256), vec![256, 9, 84, 84]);
        assert_eq!(
            PIX.contract_form(),
            (runtime::ObsKind::Pixels, vec![9, 84, 84], 3)
        );
        let state = ObsShape::State { dim: 5 };
        assert_eq!(
            (state.frame_len(), state.obs_len(), state.history()),
            (5, 5, 0)
        );
        assert_eq!(state.batch_shape(2), vec![2, 5]);
        assert_eq!(state.contract_form(), (runtime::ObsKind::State, vec![5], 1));
    }

    #[test]
    fn the_serialised_form_is_the_one_saved_replays_hold() {
        // Replays saved before this type existed (`persist::LayoutMeta`) spell it so.
        let saved = r#"{"Pixels":{"stack":3,"height":84,"width":84}}"#;
        assert_eq!(serde_json::from_str::<ObsShape>(saved).unwrap(), PIX);
        assert_eq!(serde_json::to_string(&PIX).unwrap(), saved);
        let state = r#"{"State":{"dim":5}}"#;
        assert_eq!(
            serde_json::from_str::<ObsShape>(state).unwrap(),
            ObsShape::State { dim: 5 }
        );
    }
}
