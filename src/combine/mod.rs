//! The paper's combiners, on plain matrices of ensemble predictions.
//!
//! This module knows nothing about networks or environments: give it, per method, the
//! members' predictions on a reference set and on query tuples, and [`combine`] returns
//! SSW (docs/method.md §9); give it partial-rollout outputs and [`sswpr`](fn@sswpr)
//! returns SSWPR (§10); [`average`](fn@average) is the AVG baseline. Predictions from any
//! estimator can be combined this way (`ssw combine` on the command line).

pub mod average;
pub mod ensemble;
pub mod ssw;
pub mod sswpr;
pub mod stats;

pub use average::average;
pub use ensemble::Ensemble;
pub use ssw::{
    Combined, MethodPredictions, MethodSummary, SpreadQuantiles, SswConfig, combine,
    softmax_weights, two_method_alpha,
};
pub use sswpr::{PartialRollout, SswprEstimate, sswpr};
