//! The estimation layer: from fitted FQE and model-based ensembles to every estimate the
//! paper compares, on any set of `(state, action)` queries.
//!
//! The flow, for one evaluation policy and one behavior data set:
//! 1. [`mb_prediction_set`]: every model-based member's `Q_MB` on the query sets
//!    ([`QuerySets`]: tuples, SSW's reference set, extra value queries), recording each
//!    rollout's first `k_max` steps from the tuples, then every member's `Q_MB` at every
//!    recorded rollout state ([`RolloutIndex`] orders them).
//! 2. [`fqe_prediction_sets`]: the FQE members' predictions on the same sets and states.
//! 3. [`combination()`]: SSW on the tuples and value queries (docs/method.md §9), `alpha` at
//!    every rollout state, and SSWPR for each horizon (§10, assembled by
//!    [`partial_rollouts`]). The ensemble medians come from
//!    [`crate::combine::stats::query_medians`] and AVG from [`crate::combine::average()`].
//!
//!
//! [`bvft_choice`] selects one member or median by BVFT from their predictions on a
//! [`BvftQueries`] subsample of the logged transitions.
//!
//! The paper's reproduction (`experiment`) and the evaluation of a user's own log
//! (`evaluate`) both run this flow; this layer needs neither the JSON feature nor either
//! of them.

pub mod bvft;
pub mod combination;
pub mod document;
pub mod interval;
pub mod method;
pub mod model_predictions;
pub mod opera;
pub mod partial_rollouts;
pub mod rollout_index;
pub mod rule;
pub mod selection;
pub mod sets;

pub use bvft::{BvftChoice, BvftQueries, Candidate, bvft_choice, candidate_name};
pub use combination::{
    Combination, CombinationRequest, NamedSets, PartialRollouts, combination, ssw_against, ssw_of,
};
pub use method::{Method, MethodKind, MethodMap};
pub use model_predictions::{
    MbPredictionSet, ModelPredictionRequest, mb_prediction_set, mb_prediction_sets,
};
pub use partial_rollouts::{RolloutSpan, SswprRequest, SswprSet, sswpr_set};
pub use rollout_index::RolloutIndex;
pub use sets::{MethodSets, PredictionSets, QuerySets, fqe_prediction_sets};

// The ensemble summaries and the AVG baseline the layers above read their medians,
// spreads, quantiles and averages from.
pub use crate::combine::average;
pub use crate::combine::stats::{self, query_medians, query_summaries};
