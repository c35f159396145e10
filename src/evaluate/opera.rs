//! OPERA in an evaluation (docs/method.md §15): with `--perturbation bootstrap`, each
//! member of FQE and of the model-based ensemble is one estimator fitted on one resample
//! of the log's episodes, so the members' policy values are OPERA's bootstrap estimates;
//! the full-data estimate of each method is its ensemble median (an evaluation has no
//! `init` ensemble beside the bootstrap one). The global weights apply to the policy
//! value and to every user query's two medians.

use serde::{Deserialize, Serialize};

use crate::Result;
use crate::Scalar;
use crate::combine::opera::{OperaSolve, opera_weights};
use crate::predictions::Predictions;

/// OPERA's weights over FQE and MB in an evaluation, and the value they give.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OperaReport {
    /// Weights on FQE and MB, summing to 1 (signs unconstrained).
    pub alpha: (Scalar, Scalar),
    /// The policy value `alpha_FQE v_FQE + alpha_MB v_MB` of the two medians' values.
    pub value: Scalar,
    /// The bootstrap estimate of the combined value's mean squared error.
    pub combined_mse: Scalar,
    /// Each method's own bootstrap MSE (the diagonal of OPERA's matrix), FQE then MB.
    pub mse: (Scalar, Scalar),
    /// How the weights were solved for.
    pub solve: OperaSolve,
    /// Per user query, `alpha_FQE Q_FQE + alpha_MB Q_MB` of its two medians.
    pub queries: Vec<Scalar>,
}

/// Each member's policy value from its predictions at the first `weights.len()`
/// (initial-state) queries: `sum_q w_q Q_q / episodes`.
fn member_values(p: &Predictions, weights: &[Scalar], episodes: usize) -> Vec<Scalar> {
    (0..p.members())
        .map(|k| p.member(k).zip(weights).map(|(q, w)| w * q).sum::<Scalar>() / episodes as Scalar)
        .collect()
}

/// OPERA over FQE and MB from their members' predictions on every query (`fqe`, `mb`:
/// the initial-state queries first, weighted by `weights` over `episodes`), the two
/// medians' policy values `full` and their medians at the user queries.
///
/// # Errors
/// If a value is not finite.
pub(super) fn opera_report(
    (fqe, mb): (&Predictions, &Predictions),
    (weights, episodes): (&[Scalar], usize),
    full: (Scalar, Scalar),
    user_medians: &[(Scalar, Scalar)],
) -> Result<OperaReport> {
    let boot = [
        member_values(fqe, weights, episodes),
        member_values(mb, weights, episodes),
    ];
    let w = opera_weights(&[full.0, full.1], &boot, 1.0)?;
    Ok(OperaReport {
        alpha: (w.alpha[0], w.alpha[1]),
        value: w.apply(&[full.0, full.1]),
        combined_mse: w.combined_mse,
        mse: (w.mse[0], w.mse[3]),
        solve: w.solve,
        queries: user_medians
            .iter()
            .map(|&(f, m)| w.apply(&[f, m]))
            .collect(),
    })
}
