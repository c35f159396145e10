//! The numeric core: autodiff, networks, initialization, optimizer and input scaling.
//!
//! Everything here is generic over the problem: it knows nothing of environments,
//! policies or estimators. [`Tape`] records operations and differentiates them;
//! [`Network`] is an MLP of [`NetSpec`] layers whose [`Params`] live in one flat buffer;
//! [`Trainer`] runs allocation-free Adam steps; [`FeatureScaler`] maps declared bounds to
//! `[-1, 1]`.

pub mod adam;
pub mod init;
#[cfg(feature = "json")]
mod json;
pub mod mlp;
pub mod params;
pub mod scaling;
pub mod tape;
pub mod train;

pub use adam::{Adam, AdamConfig};
pub use mlp::{Layer, NetSpec, Network, PREDICT_BLOCK_ROWS, Predictor};
pub use params::{ParamId, ParamLayout, Params};
pub use scaling::FeatureScaler;
pub use tape::{Recorder, Tape, Var};
pub use train::{Loss, Trainer};
