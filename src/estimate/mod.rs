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
//! The paper's reproduction (`experiment`) and the evaluation of a user's own log
//! (`evaluate`) both run this flow; this layer needs neither the JSON feature nor either
//! of them.

pub mod combination;
pub mod model_predictions;
pub mod partial_rollouts;
pub mod rollout_index;

pub use combination::{Combination, CombinationRequest, combination, ssw_of};
pub use model_predictions::{MbPredictionSet, ModelPredictionRequest, mb_prediction_set};
pub use partial_rollouts::{RolloutSpan, SswprRequest, SswprSet, sswpr_set};
pub use rollout_index::RolloutIndex;

use crate::Result;
use crate::ope::FqeEnsemble;
use crate::predictions::Predictions;
use crate::states::Queries;

/// The query sets of one evaluation.
#[derive(Clone, Copy, Debug)]
pub struct QuerySets<'a> {
    /// Where SSW and SSWPR are wanted (partial rollouts are recorded from these).
    pub tuples: Queries<'a>,
    /// SSW's reference set (its spreads give the quantiles).
    pub reference: Queries<'a>,
    /// Where SSW alone is wanted (may be empty), e.g. a policy value's reset states.
    pub values: Queries<'a>,
}

/// One method's member predictions (`members x queries`) on every query set of an
/// evaluation, borrowed.
#[derive(Clone, Copy, Debug)]
pub struct MethodSets<'a> {
    /// On the tuples.
    pub tuples: &'a Predictions,
    /// On SSW's reference set.
    pub reference: &'a Predictions,
    /// On the value queries.
    pub values: &'a Predictions,
    /// On the partial-rollout states, in [`RolloutIndex`] order.
    pub rollout: &'a Predictions,
}

/// One method's member predictions on every query set, owned (see [`MethodSets`]).
#[derive(Clone, Debug, PartialEq)]
pub struct PredictionSets {
    /// On the tuples.
    pub tuples: Predictions,
    /// On SSW's reference set.
    pub reference: Predictions,
    /// On the value queries.
    pub values: Predictions,
    /// On the partial-rollout states, in [`RolloutIndex`] order.
    pub rollout: Predictions,
}

impl PredictionSets {
    /// The sets, borrowed.
    pub fn as_sets(&self) -> MethodSets<'_> {
        MethodSets {
            tuples: &self.tuples,
            reference: &self.reference,
            values: &self.values,
            rollout: &self.rollout,
        }
    }
}

/// The FQE members' predictions on every query set and at every partial-rollout state.
pub fn fqe_prediction_sets(
    fqe: &FqeEnsemble,
    sets: QuerySets<'_>,
    index: &RolloutIndex,
) -> Result<PredictionSets> {
    Ok(PredictionSets {
        tuples: fqe.predict(sets.tuples)?,
        reference: fqe.predict(sets.reference)?,
        values: fqe.predict(sets.values)?,
        rollout: fqe.predict(index.queries())?,
    })
}
