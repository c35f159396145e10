//! The Q-estimators that run, listed once ([`q_estimators`]), and what they gave one
//! candidate ([`QEstimates`]), with the lookups the reports read.

use super::actions::EvaluatedActions;
use super::fqe::FqeEstimator;
use super::models::ModelBasedEstimator;
use super::q_family::{LogFit, ModelReport, QEstimator, QOutputs, QReport, QResult, QView, Shared};
use crate::Result;
use crate::estimate::Method;
use crate::ope::{FittedFqe, StopReason};
use crate::predictions::Predictions;

/// Every Q-estimator, in the order they run, report and are combined.
pub(super) fn q_estimators<C: EvaluatedActions>() -> Vec<Box<dyn QEstimator<C>>> {
    vec![Box::new(FqeEstimator), Box::new(ModelBasedEstimator)]
}

/// What the Q-estimators gave one candidate, in [`q_estimators`]' order.
pub(super) struct QEstimates<C: EvaluatedActions> {
    /// Those that ran.
    pub(super) ran: Vec<QOutputs<C>>,
    /// Why the others did not.
    pub(super) skipped: Vec<String>,
}

impl<C: EvaluatedActions> QEstimates<C> {
    /// Every estimator's estimates for the candidate of `view`, each from its part of
    /// `shared` (in [`q_estimators`]' order).
    ///
    /// # Errors
    /// As [`QEstimator::estimate`].
    pub(super) fn estimate(shared: &[Shared], view: &QView<'_, C>) -> Result<Self> {
        let (mut ran, mut skipped) = (Vec::new(), Vec::new());
        for (e, s) in q_estimators::<C>().iter().zip(shared) {
            match e.estimate(s.as_deref(), view)? {
                QResult::Ran(o) => ran.push(*o),
                QResult::Skipped(why) => skipped.push(why),
            }
        }
        Ok(QEstimates { ran, skipped })
    }

    /// The outputs of `method`, if it ran.
    pub(super) fn of(&self, method: Method) -> Option<&QOutputs<C>> {
        self.ran.iter().find(|o| o.method == method)
    }

    /// The first Q-networks among them (what the doubly robust estimators correct).
    pub(super) fn networks(&self) -> Option<&FittedFqe> {
        self.ran.iter().find_map(|o| o.networks.as_ref())
    }

    /// The first model-based report among them.
    pub(super) fn model(&self) -> Option<&ModelReport> {
        self.ran.iter().find_map(|o| match &o.report {
            QReport::Model(m) => Some(&**m),
            QReport::Fqe(_) => None,
        })
    }

    /// FQE's members' stops (empty without FQE).
    pub(super) fn fqe_stops(&self) -> Vec<(StopReason, usize)> {
        self.ran
            .iter()
            .find_map(|o| match &o.report {
                QReport::Fqe(s) => Some(s.clone()),
                QReport::Model(_) => None,
            })
            .unwrap_or_default()
    }

    /// Each that ran with its members' predictions on every query.
    pub(super) fn members(&self) -> Vec<(Method, &Predictions)> {
        self.ran.iter().map(|o| (o.method, &o.tuples)).collect()
    }
}

/// Every estimator's shared part for the log of `at` (in [`q_estimators`]' order).
///
/// # Errors
/// As [`QEstimator::fit_shared`].
pub(super) fn fit_shared<C: EvaluatedActions>(at: &LogFit<'_, C>) -> Result<Vec<Shared>> {
    q_estimators::<C>()
        .iter()
        .map(|e| e.fit_shared(at))
        .collect()
}
