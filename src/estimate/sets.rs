//! The query sets of one evaluation and each method's member predictions on them.

use super::rollout_index::RolloutIndex;
use crate::Result;
use crate::ope::FittedFqe;
use crate::predictions::Predictions;
use crate::states::{Queries, QueryColumn};

/// The query sets of one evaluation.
pub struct QuerySets<'a, C: QueryColumn = Vec<usize>> {
    /// Where SSW and SSWPR are wanted (partial rollouts are recorded from these).
    pub tuples: Queries<'a, C>,
    /// SSW's reference set (its spreads give the quantiles).
    pub reference: Queries<'a, C>,
    /// Where SSW alone is wanted (may be empty), e.g. a policy value's reset states.
    pub values: Queries<'a, C>,
}

impl<C: QueryColumn> Clone for QuerySets<'_, C> {
    fn clone(&self) -> Self {
        *self
    }
}

impl<C: QueryColumn> Copy for QuerySets<'_, C> {}

impl<C: QueryColumn> std::fmt::Debug for QuerySets<'_, C> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("QuerySets")
            .field("tuples", &self.tuples)
            .field("reference", &self.reference)
            .field("values", &self.values)
            .finish()
    }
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
///
/// # Errors
/// If a query set does not fit the members' networks.
pub fn fqe_prediction_sets(
    fqe: &FittedFqe,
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
