//! OPERA from fitted ensembles (docs/method.md §15): when every member of each method's
//! ensemble is one estimator fitted on one bootstrap resample of the data, the members'
//! values are OPERA's bootstrap estimates and each ensemble median its full-data
//! estimate. This module turns members' predictions into their values, solves OPERA's
//! global weights around the full-data values and applies them to any per-query medians.
//! The reproduction (two methods per pair, from the values its results record), a user's
//! evaluation (from the members' predictions at the log's initial states) and `ssw
//! combine --rule opera` (any number of methods, from the values given) all go through
//! it.
//!
//! ```
//! use ssw::estimate::opera::{OperaWeighting, weighting, weigh};
//!
//! // FQE's resampled values scatter less around its full-data value than MB's.
//! let w = weigh(&[10.0, 12.0], &[vec![9.9, 10.1, 10.0], vec![11.0, 13.0, 12.0]], 1.0)?;
//! let two: OperaWeighting = weighting(&w, (10.0, 12.0));
//! assert!(two.alpha.0 > 0.9 && (two.alpha.0 + two.alpha.1 - 1.0).abs() < 1e-12);
//! # Ok::<(), ssw::Error>(())
//! ```

use serde::{Deserialize, Serialize};

use crate::combine::opera::{OperaSolve, OperaWeights, opera_weights};
use crate::predictions::Predictions;
use crate::{Result, Scalar};

/// OPERA's weights over FQE and MB and the value they give: what the reproduction
/// records per pair, and the core of an evaluation's [`OperaReport`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OperaWeighting {
    /// Weights on FQE and MB, summing to 1 (signs unconstrained).
    pub alpha: (Scalar, Scalar),
    /// The policy value they give, `alpha_FQE v_FQE + alpha_MB v_MB` of the full-data
    /// values.
    pub value: Scalar,
    /// The bootstrap estimate of that value's mean squared error.
    pub combined_mse: Scalar,
}

/// OPERA over FQE and MB in an evaluation: the [weighting](OperaWeighting), each
/// method's own bootstrap MSE, how the weights were solved and their value at every user
/// query.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OperaReport {
    /// The weights and the policy value they give.
    #[serde(flatten)]
    pub weighting: OperaWeighting,
    /// Each method's own bootstrap MSE (the diagonal of OPERA's matrix), FQE then MB.
    pub mse: (Scalar, Scalar),
    /// How the weights were solved for.
    pub solve: OperaSolve,
    /// Per user query, `alpha_FQE Q_FQE + alpha_MB Q_MB` of its two medians.
    pub queries: Vec<Scalar>,
}

/// OPERA's weights over methods whose full-data values are `full` and whose
/// bootstrap-refit values are `members[k]` (as many for every method), the resamples
/// holding `resample_fraction` of the data each.
///
/// # Errors
/// As [`crate::combine::opera_weights`]: no method or member value, ragged values, a
/// value that is not finite, or a fraction outside `(0, 1]`.
pub fn weigh(
    full: &[Scalar],
    members: &[Vec<Scalar>],
    resample_fraction: Scalar,
) -> Result<OperaWeights> {
    opera_weights(full, members, resample_fraction)
}

/// Two methods' weights as the reproduction records them, with the value they give the
/// full-data values `(fqe, mb)`.
///
/// # Panics
/// If `weights` is not over exactly two methods.
#[track_caller]
pub fn weighting(weights: &OperaWeights, (fqe, mb): (Scalar, Scalar)) -> OperaWeighting {
    assert_eq!(weights.alpha.len(), 2, "OPERA over FQE and MB");
    OperaWeighting {
        alpha: (weights.alpha[0], weights.alpha[1]),
        value: weights.apply(&[fqe, mb]),
        combined_mse: weights.combined_mse,
    }
}

/// OPERA over FQE and MB from their full-data values `full` and their members' values
/// (bootstrap refits); `None` without member values (results written before they were
/// recorded), with ragged ones, or when the weights cannot be solved.
pub fn two_methods(
    full: (Scalar, Scalar),
    (fqe_members, mb_members): (&[Scalar], &[Scalar]),
) -> Option<OperaWeighting> {
    let w = weigh(
        &[full.0, full.1],
        &[fqe_members.to_vec(), mb_members.to_vec()],
        1.0,
    )
    .ok()?;
    Some(weighting(&w, full))
}

/// `sum_k alpha_k medians[k][i]` per query `i`: the weights applied to each method's
/// per-query medians.
///
/// # Panics
/// If `medians` does not hold one row per weight, or the rows differ in length.
#[track_caller]
pub fn weighted_medians(alpha: &[Scalar], medians: &[&[Scalar]]) -> Vec<Scalar> {
    assert_eq!(alpha.len(), medians.len(), "one median row per weight");
    let n = medians.first().map_or(0, |m| m.len());
    assert!(
        medians.iter().all(|m| m.len() == n),
        "median rows of one length"
    );
    (0..n)
        .map(|i| alpha.iter().zip(medians).map(|(a, m)| a * m[i]).sum())
        .collect()
}

/// Each member's policy value from its predictions at the first `weights.len()` queries
/// (the initial-state queries, each with its action's probability): `sum_q w_q Q_q /
/// episodes`.
pub fn member_values(p: &Predictions, weights: &[Scalar], episodes: usize) -> Vec<Scalar> {
    (0..p.members())
        .map(|k| p.member(k).zip(weights).map(|(q, w)| w * q).sum::<Scalar>() / episodes as Scalar)
        .collect()
}

/// OPERA in an evaluation: from FQE's and MB's members' predictions on every query (the
/// initial-state queries first, weighted by `weights` over `episodes`), the two medians'
/// policy values `full` and their medians `(fqe, mb)` at the user queries.
///
/// # Errors
/// If a value is not finite, or the weights cannot be solved.
pub fn evaluation_report(
    (fqe, mb): (&Predictions, &Predictions),
    (weights, episodes): (&[Scalar], usize),
    full: (Scalar, Scalar),
    user_medians: (&[Scalar], &[Scalar]),
) -> Result<OperaReport> {
    let members = [
        member_values(fqe, weights, episodes),
        member_values(mb, weights, episodes),
    ];
    let w = weigh(&[full.0, full.1], &members, 1.0)?;
    Ok(OperaReport {
        weighting: weighting(&w, full),
        mse: (w.mse[0], w.mse[3]),
        solve: w.solve,
        queries: weighted_medians(&w.alpha, &[user_medians.0, user_medians.1]),
    })
}
