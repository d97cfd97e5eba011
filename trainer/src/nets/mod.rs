//! The networks of D3rQ (D3RQ.md, "Networks"): encoder, actor, double critic.

mod actor;
mod critic;
mod encoder;
pub mod layers;
pub mod native_conv;

pub use actor::Actor;
pub use critic::{Critic, HEADS};
pub use encoder::{conv_layers, ConvLayer, Encoder, EncoderTape};
