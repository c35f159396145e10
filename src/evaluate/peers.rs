//! The published peers in an evaluation: OPERA's weights over the paper's pair, FQE and
//! MB, from their bootstrap members (docs/method.md §15; OPERA-ALL weighs every value
//! estimator, `aggregate`) and BVFT's choice among every Q-estimator's members and
//! medians (§16).

use super::actions::EvaluatedActions;
use super::prepared_log::PreparedLog;
use super::q_estimates::QEstimates;
use super::{Estimates, EstimatorOutputs, EvaluateConfig, QueryResult};
use crate::env::UserTask;
use crate::estimate::Method;
use crate::estimate::bvft::BvftReport;
use crate::estimate::bvft::MethodCandidates;
use crate::estimate::opera::OperaReport;
use crate::ope::Perturbation;
use crate::predictions::Predictions;
use crate::{Result, Scalar};

/// OPERA over FQE and MB (docs/method.md §15), with bootstrap members and both run:
/// from their members' predictions on every query (in `q`),
/// the medians' policy `value` and, at the `user` queries, their medians; the first
/// `weights.len()` queries are the initial states, over `episodes`.
pub(super) fn opera_of<C: EvaluatedActions>(
    config: &EvaluateConfig,
    q: &QEstimates<C>,
    value: &Estimates,
    (user, weights, episodes): (&[QueryResult], &[Scalar], usize),
) -> Result<Option<OperaReport>> {
    let (Perturbation::Bootstrap, Some(fqe), Some(mb), Some(v_mb)) = (
        config.perturbation,
        q.of(Method::Fqe),
        q.of(Method::Mb),
        value[Method::Mb],
    ) else {
        return Ok(None);
    };
    let median = |m: Method| -> Vec<Scalar> {
        user.iter()
            .map(|q| q.estimates[m].unwrap_or(Scalar::NAN))
            .collect()
    };
    let (fqe_medians, mb_medians) = (median(Method::Fqe), median(Method::Mb));
    crate::estimate::opera::evaluation_report(
        (&fqe.tuples, &mb.tuples),
        (weights, episodes),
        (value[Method::Fqe].unwrap_or(Scalar::NAN), v_mb),
        (&fqe_medians, &mb_medians),
    )
    .map(Some)
}

/// BVFT among every Q-estimator's members and medians, when it ran (a policy acting in
/// any state, `bvft_transitions > 0`); values at the first `n_init` queries with weights
/// `w`.
pub(super) fn bvft_report<C: EvaluatedActions>(
    est: &EstimatorOutputs<C>,
    (n_init, w): (usize, &[Scalar]),
    used: usize,
    log: &PreparedLog<C>,
    task: &UserTask,
) -> Result<Option<BvftReport>> {
    let Some(queries) = &est.bvft else {
        return Ok(None);
    };
    let ran: Vec<_> = est
        .q
        .ran
        .iter()
        .filter_map(|o| {
            Some((
                o.method,
                o.on_bvft.as_ref()?,
                first_queries(&o.tuples, n_init),
            ))
        })
        .collect();
    if ran.len() < 2 {
        return Ok(None);
    }
    let methods: Vec<MethodCandidates<'_>> = ran
        .iter()
        .map(|(m, on, initial)| MethodCandidates {
            name: m.name(),
            on_queries: on,
            initial,
        })
        .collect();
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
