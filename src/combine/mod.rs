//! The paper's combiners, on plain matrices of ensemble predictions.
//!
//! This module knows nothing about networks or environments: give it, per method, the
//! members' predictions on a reference set and on query tuples, and [`combine`] returns
//! SSW (docs/method.md §9) and [`combine_with`] its pooled variant PSSW (§9.1); give it partial-rollout outputs and [`sswpr`](fn@sswpr)
//! returns SSWPR (§10); [`average`](fn@average) is the AVG baseline;
//! [`opera`](mod@opera) weighs estimators by their bootstrap MSE (§15) and
//! [`bvft`](fn@bvft) selects one candidate Q function by a Bellman tournament (§16). Predictions from any
//! estimator can be combined this way (`ssw combine` on the command line).

pub mod average;
pub mod bvft;
pub mod ensemble;
pub mod opera;
pub mod ssw;
pub mod sswpr;
pub mod stats;

pub use average::average;
pub use bvft::{BvftConfig, BvftData, BvftSelection, bvft};
pub use ensemble::Ensemble;
pub use opera::{OperaSolve, OperaWeights, opera_weights};
pub use ssw::{
    Combined, MethodPredictions, MethodSummary, SpreadQuantiles, SpreadReference, SswConfig,
    combine, combine_with, softmax_weights, two_method_alpha,
};
pub use sswpr::{PartialRollout, SswprEstimate, sswpr, sswpr_refit};
