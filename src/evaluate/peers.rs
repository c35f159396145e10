//! The published peers in an evaluation: OPERA's weights over FQE and MB from their
//! bootstrap members (docs/method.md §15) and BVFT's choice among both methods' members
//! and medians (§16).

use super::actions::EvaluatedActions;
use super::models::ModelBased;
use super::prepared_log::PreparedLog;
use super::{Estimates, EstimatorOutputs, EvaluateConfig, QueryResult};
use crate::env::UserTask;
use crate::estimate::Method;
use crate::estimate::bvft::BvftReport;
use crate::estimate::bvft::MethodCandidates;
use crate::estimate::opera::OperaReport;
use crate::ope::Perturbation;
use crate::predictions::Predictions;
use crate::{Result, Scalar};

/// OPERA over FQE and MB (docs/method.md §15), with bootstrap members and the
/// model-based side run: from the members' predictions on every query (`q_fqe`, `mb`),
/// the medians' policy `value` and, at the `user` queries, their medians; the first
/// `weights.len()` queries are the initial states, over `episodes`.
pub(super) fn opera_of(
    config: &EvaluateConfig,
    (q_fqe, mb): (&Predictions, Option<&ModelBased>),
    value: &Estimates,
    (user, weights, episodes): (&[QueryResult], &[Scalar], usize),
) -> Result<Option<OperaReport>> {
    let (Perturbation::Bootstrap, Some(mb), Some(v_mb)) =
        (config.perturbation, mb, value[Method::Mb])
    else {
        return Ok(None);
    };
    let median = |m: Method| -> Vec<Scalar> {
        user.iter()
            .map(|q| q.estimates[m].unwrap_or(Scalar::NAN))
            .collect()
    };
    let (fqe, mb_medians) = (median(Method::Fqe), median(Method::Mb));
    crate::estimate::opera::evaluation_report(
        (q_fqe, &mb.tuples),
        (weights, episodes),
        (value[Method::Fqe].unwrap_or(Scalar::NAN), v_mb),
        (&fqe, &mb_medians),
    )
    .map(Some)
}

/// BVFT among both methods' members and medians, when it ran (a policy acting in any
/// state, `bvft_transitions > 0`); values at the first `n_init` queries with weights `w`.
pub(super) fn bvft_report<C: EvaluatedActions>(
    est: &EstimatorOutputs<C>,
    (n_init, w): (usize, &[Scalar]),
    used: usize,
    log: &PreparedLog<C>,
    task: &UserTask,
) -> Result<Option<BvftReport>> {
    let (Some((queries, fqe_on)), Some(mb)) = (&est.bvft, &est.mb) else {
        return Ok(None);
    };
    let (fqe_init, mb_init) = (
        first_queries(&est.q_fqe, n_init),
        first_queries(&mb.tuples, n_init),
    );
    let methods = [
        MethodCandidates {
            name: Method::Fqe.name(),
            on_queries: fqe_on,
            initial: &fqe_init,
        },
        MethodCandidates {
            name: Method::Mb.name(),
            on_queries: &mb.on_bvft,
            initial: &mb_init,
        },
    ];
    let at = (w, used);
    crate::estimate::bvft::evaluation_report(queries, &log.data, task.spec().gamma, &methods, at)
        .map(Some)
}

/// The predictions on the first `n` queries.
pub(super) fn first_queries(p: &Predictions, n: usize) -> Predictions {
    let rows: Vec<Vec<Scalar>> = p
        .member_rows()
        .into_iter()
        .map(|mut r| {
            r.truncate(n);
            r
        })
        .collect();
    // Invariant: rows cut from valid predictions are equal-length and non-empty.
    Predictions::from_member_rows(&rows).expect("rows of equal length")
}
