//! One evaluation's combination of member predictions: SSW (docs/method.md §9) on the
//! tuples and the value queries, and SSWPR (§10) from the model-based members' partial
//! rollouts, for any quantile level `c` and horizons `k` (ablations re-run it on the
//! same predictions); beside them PSSW (§9.1), SSW against the pooled reference spreads.

use super::partial_rollouts::{SswprRequest, sswpr_set};
use super::rollout_index::RolloutIndex;
use super::sets::MethodSets;
use crate::combine::{
    Combined, Ensemble, MethodPredictions, SpreadReference, SswConfig, combine_with,
};
use crate::ope::ModelPath;
use crate::predictions::Predictions;
use crate::states::QueryColumn;
use crate::{Error, Result, Scalar};

/// Everything one combination produces.
#[derive(Clone, Debug, PartialEq)]
pub struct Combination {
    /// SSW per tuple.
    pub ssw: Vec<Scalar>,
    /// FQE's instability per tuple.
    pub u_fqe: Vec<Scalar>,
    /// The model-based method's instability per tuple.
    pub u_mb: Vec<Scalar>,
    /// SSW's weight on the model-based median per tuple (`alpha`).
    pub alpha: Vec<Scalar>,
    /// SSW per value query.
    pub value_ssw: Vec<Scalar>,
    /// SSWPR per tuple, one vector per requested horizon.
    pub sswpr: Vec<Vec<Scalar>>,
    /// SSWPR's step weights averaged over the tuples, per requested horizon.
    pub sswpr_weights: Vec<Vec<Scalar>>,
    /// Per requested horizon, each refit's SSWPR per tuple (`members x tuples`; refit `b`
    /// from model `b`'s rollout and FQE/model pair `b` alone, docs/method.md §18).
    pub sswpr_refits: Vec<Predictions>,
    /// PSSW (docs/method.md §9.1) per tuple.
    pub pssw: Vec<Scalar>,
    /// PSSW's weight on the model-based median per tuple.
    pub pssw_alpha: Vec<Scalar>,
}

/// What to combine: both methods' predictions on every set, the model-based partial
/// rollouts from the tuples and their flattened states.
#[derive(Debug)]
pub struct CombinationRequest<'a, C: QueryColumn = Vec<usize>> {
    /// FQE's member predictions.
    pub fqe: MethodSets<'a>,
    /// The model-based members' predictions.
    pub mb: MethodSets<'a>,
    /// `members x tuples` partial rollouts.
    pub paths: &'a [Vec<ModelPath<C>>],
    /// Their flattened states (the `rollout` predictions' order).
    pub index: &'a RolloutIndex<C>,
    /// SSW's quantile level.
    pub c: Scalar,
    /// SSWPR horizons, each at most the recorded rollout length.
    pub ks: &'a [usize],
    /// Discount.
    pub gamma: Scalar,
}

/// SSW of named methods, each given as `(name, reference predictions, query
/// predictions)` (`members x queries` each).
///
/// # Errors
/// As [`crate::combine::combine`].
pub fn ssw_of(methods: &[(&str, &Predictions, &Predictions)], c: Scalar) -> Result<Combined> {
    ssw_against(methods, c, SpreadReference::Own)
}

/// [`ssw_of`] with the instabilities measured against `reference` (PSSW with
/// [`SpreadReference::Pooled`]).
///
/// # Errors
/// As [`crate::combine::combine`].
pub fn ssw_against(
    methods: &[(&str, &Predictions, &Predictions)],
    c: Scalar,
    reference: SpreadReference,
) -> Result<Combined> {
    let methods = methods
        .iter()
        .map(|&(name, reference, query)| {
            Ok(MethodPredictions {
                name: name.to_string(),
                reference: Ensemble::from_predictions(
                    &format!("{name} reference"),
                    reference.clone(),
                )?,
                query: Ensemble::from_predictions(&format!("{name} query"), query.clone())?,
            })
        })
        .collect::<Result<Vec<_>>>()?;
    combine_with(&methods, &SswConfig { c }.check()?, reference)
}

/// SSW and SSWPR of one evaluation (see [`CombinationRequest`]). FQE member `j` pairs
/// with model `j` in SSWPR.
///
/// # Errors
/// If the two methods' member counts differ, or as [`crate::combine::combine`] and
/// [`super::sswpr_set`].
pub fn combination<C: QueryColumn>(request: &CombinationRequest<'_, C>) -> Result<Combination> {
    let (fqe, mb) = (request.fqe, request.mb);
    let members = fqe.tuples.members();
    if mb.tuples.members() != members || request.paths.len() != members {
        return Err(Error::shape(
            "SSWPR members (FQE, model-based, rollouts)",
            members,
            mb.tuples.members().min(request.paths.len()),
        ));
    }
    let pair = |f: &'_ Predictions, m: &'_ Predictions| -> Result<Combined> {
        ssw_of(
            &[("fqe", fqe.reference, f), ("mb", mb.reference, m)],
            request.c,
        )
    };
    let on_tuples = pair(fqe.tuples, mb.tuples)?;
    let pooled = ssw_against(
        &[
            ("fqe", fqe.reference, fqe.tuples),
            ("mb", mb.reference, mb.tuples),
        ],
        request.c,
        SpreadReference::Pooled,
    )?;
    let pssw_alpha = pooled.methods[1].weight.clone();
    let value_ssw = if fqe.values.queries() == 0 {
        Vec::new()
    } else {
        pair(fqe.values, mb.values)?.estimate
    };
    // alpha (the model-based weight) at every rollout state, from the full ensembles.
    let alpha: Vec<Scalar> = if request.index.is_empty() {
        Vec::new()
    } else {
        pair(fqe.rollout, mb.rollout)?.methods[1].weight.clone()
    };
    let spans = request.index.spans(request.paths);
    let sswpr = sswpr_set(
        &SswprRequest {
            spans: &spans,
            first: fqe.rollout,
            second: mb.rollout,
            alpha: &alpha,
            gamma: request.gamma,
        },
        request.ks,
    )?;
    let [f, m] = <[_; 2]>::try_from(on_tuples.methods)
        .map_err(|_| Error::input("SSW", "two methods in, two out"))?;
    Ok(Combination {
        ssw: on_tuples.estimate,
        u_fqe: f.instability,
        u_mb: m.instability,
        alpha: m.weight,
        value_ssw,
        sswpr: sswpr.estimates,
        sswpr_weights: sswpr.mean_weights,
        sswpr_refits: sswpr.refits,
        pssw: pooled.estimate,
        pssw_alpha,
    })
}
