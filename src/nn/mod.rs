//! The numeric core: autodiff, networks, initialization, optimizer, gradient checks.
//!
//! Everything here is generic over the problem: it knows nothing of environments,
//! policies or estimators. [`Tape`] records operations and differentiates them;
//! [`Network`] is an MLP of [`NetSpec`] layers whose [`Params`] live in one flat buffer;
//! [`Trainer`] runs allocation-free Adam steps; [`GradCheck`] compares a recording's
//! gradients with central differences. All of it is generic over the [`Float`]
//! precision (`f32` or `f64`, default `f64`); gradient checks run in `f64`. [`InPrecision`]
//! holds either instance of a precision-generic type, for the layers above the estimators.

pub mod adam;
pub mod float;
pub mod gradcheck;
pub mod in_precision;
pub mod init;
#[cfg(feature = "json")]
mod json;
pub mod mlp;
pub mod params;
mod simd;
pub mod tape;
pub mod train;

pub use adam::{Adam, AdamConfig};
pub use float::{Float, Precision, cast_into, cast_mat};
pub use gradcheck::{GradCheck, GradEntry, GradReport};
pub use in_precision::{Family, InPrecision, PrecisionTag};
pub(crate) use in_precision::{each_precision, map_precision};
pub use mlp::{Layer, NetSpec, Network, PREDICT_BLOCK_ROWS, Predictor};
pub use params::{ParamId, ParamLayout, Params};
pub use tape::{Recorder, Tape, Var};
pub use train::{Loss, Trainer};
