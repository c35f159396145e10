//! The numeric core: autodiff, networks, initialization, optimizer, gradient checks.
//!
//! Everything here is generic over the problem: it knows nothing of environments,
//! policies or estimators. [`Tape`] records operations and differentiates them;
//! [`Network`] is an MLP of [`NetSpec`] layers whose [`Params`] live in one flat buffer;
//! [`Trainer`] runs allocation-free Adam steps; [`GradCheck`] compares a recording's
//! gradients with central differences.

pub mod adam;
pub mod gradcheck;
pub mod init;
#[cfg(feature = "json")]
mod json;
pub mod mlp;
pub mod params;
pub mod tape;
pub mod train;

pub use adam::{Adam, AdamConfig};
pub use gradcheck::{GradCheck, GradEntry, GradReport};
pub use mlp::{Layer, NetSpec, Network, PREDICT_BLOCK_ROWS, Predictor};
pub use params::{ParamId, ParamLayout, Params};
pub use tape::{Recorder, Tape, Var};
pub use train::{Loss, Trainer};
