//! One evaluation's combination of member predictions: SSW (docs/method.md §9) of any
//! number of Q-estimators on the tuples and the value queries, and SSWPR (§10) from a
//! model-based method's partial rollouts valued by a Q-function method, for any quantile
//! level `c` and horizons `k` (ablations re-run it on the same predictions); beside them
//! PSSW (§9.1), SSW against the pooled reference spreads.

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
    /// Per method (in the request's order), its instability per tuple.
    pub instability: Vec<Vec<Scalar>>,
    /// Per method, SSW's weight on its median per tuple.
    pub weights: Vec<Vec<Scalar>>,
    /// SSW per value query.
    pub value_ssw: Vec<Scalar>,
    /// SSWPR per tuple, one vector per requested horizon.
    pub sswpr: Vec<Vec<Scalar>>,
    /// SSWPR's step weights averaged over the tuples, per requested horizon.
    pub sswpr_weights: Vec<Vec<Scalar>>,
    /// Per requested horizon, each refit's SSWPR per tuple (`members x tuples`; refit `b`
    /// from model `b`'s rollout and Q-function/model pair `b` alone, docs/method.md §18).
    pub sswpr_refits: Vec<Predictions>,
    /// PSSW (docs/method.md §9.1) per tuple.
    pub pssw: Vec<Scalar>,
    /// Per method, PSSW's weight on its median per tuple.
    pub pssw_weights: Vec<Vec<Scalar>>,
}

/// One Q-estimator of a combination: its name and its members' predictions on every set.
#[derive(Clone, Copy, Debug)]
pub struct NamedSets<'a> {
    /// Its name (in error messages).
    pub name: &'a str,
    /// Its members' predictions.
    pub sets: MethodSets<'a>,
}

/// SSWPR's pair (docs/method.md §10): a model-based method whose members' partial
/// rollouts were recorded from the tuples, and the Q-function method that values the
/// states they reach; both indices into [`CombinationRequest::methods`].
#[derive(Debug)]
pub struct PartialRollouts<'a, C: QueryColumn = Vec<usize>> {
    /// The model-based method.
    pub model: usize,
    /// The Q-function method.
    pub q_function: usize,
    /// `members x tuples` partial rollouts of the model's members.
    pub paths: &'a [Vec<ModelPath<C>>],
    /// Their flattened states (the `rollout` predictions' order).
    pub index: &'a RolloutIndex<C>,
    /// SSWPR horizons, each at most the recorded rollout length.
    pub ks: &'a [usize],
}

/// What to combine: every Q-estimator's predictions on every set (SSW and PSSW weigh
/// them all), and SSWPR's pair.
#[derive(Debug)]
pub struct CombinationRequest<'a, C: QueryColumn = Vec<usize>> {
    /// The Q-estimators, in order (the paper's FQE then MB).
    pub methods: &'a [NamedSets<'a>],
    /// SSWPR's pair and its rollouts.
    pub rollouts: PartialRollouts<'a, C>,
    /// SSW's quantile level.
    pub c: Scalar,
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

/// SSW, PSSW and SSWPR of one evaluation (see [`CombinationRequest`]). In SSWPR, the
/// Q-function's member `j` pairs with the model's member `j`.
///
/// # Errors
/// If no method is given, the pair's indices are out of range or equal, the member
/// counts differ, or as [`crate::combine::combine`] and [`super::sswpr_set`].
pub fn combination<C: QueryColumn>(request: &CombinationRequest<'_, C>) -> Result<Combination> {
    let (methods, r) = (request.methods, &request.rollouts);
    let [first, model, q] = checked_methods(request)?;
    let tuples = on(methods, |s| s.tuples);
    let on_tuples = ssw_of(&tuples, request.c)?;
    let pooled = ssw_against(&tuples, request.c, SpreadReference::Pooled)?;
    let value_ssw = if first.sets.values.queries() == 0 {
        Vec::new()
    } else {
        ssw_of(&on(methods, |s| s.values), request.c)?.estimate
    };
    // The model's weight at every rollout state, from SSW of the pair's full ensembles.
    let pair = [
        (q.name, q.sets.reference, q.sets.rollout),
        (model.name, model.sets.reference, model.sets.rollout),
    ];
    let alpha: Vec<Scalar> = if r.index.is_empty() {
        Vec::new()
    } else {
        ssw_of(&pair, request.c)?.methods[1].weight.clone()
    };
    let spans = r.index.spans(r.paths);
    let sswpr = sswpr_set(
        &SswprRequest {
            spans: &spans,
            first: q.sets.rollout,
            second: model.sets.rollout,
            alpha: &alpha,
            gamma: request.gamma,
        },
        r.ks,
    )?;
    let (instability, weights) = on_tuples
        .methods
        .into_iter()
        .map(|m| (m.instability, m.weight))
        .unzip();
    Ok(Combination {
        ssw: on_tuples.estimate,
        instability,
        weights,
        value_ssw,
        sswpr: sswpr.estimates,
        sswpr_weights: sswpr.mean_weights,
        sswpr_refits: sswpr.refits,
        pssw: pooled.estimate,
        pssw_weights: pooled.methods.into_iter().map(|m| m.weight).collect(),
    })
}

/// [`combination`] of the paper's pair, FQE then MB: SSW and PSSW of both, SSWPR from
/// the model-based members' partial rollouts `paths` (flattened by `index`, horizons `ks`)
/// valued by FQE.
///
/// # Errors
/// As [`combination`].
pub fn fqe_and_mb<C: QueryColumn>(
    (fqe, mb): (MethodSets<'_>, MethodSets<'_>),
    (paths, index): (&[Vec<ModelPath<C>>], &RolloutIndex<C>),
    ks: &[usize],
    (c, gamma): (Scalar, Scalar),
) -> Result<Combination> {
    let methods = [
        NamedSets {
            name: "fqe",
            sets: fqe,
        },
        NamedSets {
            name: "mb",
            sets: mb,
        },
    ];
    combination(&CombinationRequest {
        methods: &methods,
        rollouts: PartialRollouts {
            model: 1,
            q_function: 0,
            paths,
            index,
            ks,
        },
        c,
        gamma,
    })
}

/// Each method as SSW reads it: its name, its reference predictions and those `pick` takes.
fn on<'a>(
    methods: &[NamedSets<'a>],
    pick: fn(MethodSets<'a>) -> &'a Predictions,
) -> Vec<(&'a str, &'a Predictions, &'a Predictions)> {
    methods
        .iter()
        .map(|m| (m.name, m.sets.reference, pick(m.sets)))
        .collect()
}

/// The request's first method, SSWPR's model and its Q-function, checked: the pair's
/// indices in range and distinct, every method and the rollouts of one member count.
fn checked_methods<'a, C: QueryColumn>(
    request: &CombinationRequest<'a, C>,
) -> Result<[&'a NamedSets<'a>; 3]> {
    let methods = request.methods;
    let r = &request.rollouts;
    let (Some(first), Some(model), Some(q)) = (
        methods.first(),
        methods.get(r.model),
        methods.get(r.q_function),
    ) else {
        return Err(Error::input(
            "SSW",
            format!(
                "{} methods, SSWPR's pair ({}, {})",
                methods.len(),
                r.model,
                r.q_function
            ),
        ));
    };
    if r.model == r.q_function {
        return Err(Error::input(
            "SSWPR",
            "the model and the Q-function are one method",
        ));
    }
    let members = first.sets.tuples.members();
    if let Some(m) = methods.iter().find(|m| m.sets.tuples.members() != members) {
        return Err(Error::shape(
            format!("{} members", m.name),
            members,
            m.sets.tuples.members(),
        ));
    }
    if r.paths.len() != members {
        return Err(Error::shape("SSWPR rollouts", members, r.paths.len()));
    }
    Ok([first, model, q])
}
