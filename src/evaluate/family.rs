//! The value estimators beside FQE and the model-based ensemble: an open set, one type
//! per member behind [`ValueEstimator`], listed once in [`value_estimators`]. Each
//! reads one candidate's view of the log (with FQE's fitted members, the Q-function a
//! doubly robust estimator corrects) and gives its values with their bootstrap refits
//! and its report; after every estimator has run, it adds its own warnings and names its
//! methods in the others'. The evaluation merges their values into `value`, their refits
//! into the intervals and the aggregates over every value estimator, without knowing how
//! many there are. Today the family has one member, the importance-sampling estimators
//! ([`super::importance`]); adding another (a DICE estimator, say) is one type here and
//! one line in [`value_estimators`].

use super::actions::EvaluatedActions;
use super::importance::{self, ImportanceReport};
use super::prepared_log::PreparedLog;
use super::{Estimates, EvalPolicy, EvaluateConfig, Warning};
use crate::env::UserTask;
use crate::estimate::Method;
use crate::ope::FittedFqe;
use crate::progress::Progress;
use crate::{Result, Scalar};

/// What a value estimator reads of one candidate's evaluation.
pub(super) struct CandidateView<'a, C: EvaluatedActions> {
    pub(super) task: &'a UserTask,
    pub(super) log: &'a PreparedLog<C>,
    pub(super) policy: &'a EvalPolicy,
    /// FQE's fitted members: the Q-function the doubly robust estimators correct.
    pub(super) fqe: &'a FittedFqe,
    pub(super) config: &'a EvaluateConfig,
    pub(super) progress: &'a dyn Progress,
}

/// What a member of the family reports in `evaluation.json`.
#[derive(Clone, Debug)]
pub(super) enum FamilyReport {
    /// The importance-sampling estimators' weights (`Evaluation::importance`).
    Importance(ImportanceReport),
}

/// What a value estimator gives one candidate.
pub(super) struct ValueOutputs {
    /// Each of its methods' value, where it has one.
    pub(super) values: Vec<(Method, Scalar)>,
    /// Each method's values on the bootstrap refits (empty without a bootstrap
    /// perturbation): what its interval is from.
    pub(super) refits: Vec<(Method, Vec<Scalar>)>,
    /// Its report.
    pub(super) report: FamilyReport,
}

/// One member of the family (see the [module documentation](self)).
pub(super) trait ValueEstimator<C: EvaluatedActions>: Sync {
    /// Its estimates for the candidate of `view`, `None` where it does not run (no
    /// propensities and none to be estimated).
    ///
    /// # Errors
    /// If the policy or FQE's prediction fails.
    fn estimate(&self, view: &CandidateView<'_, C>) -> Result<Option<ValueOutputs>>;

    /// Its warnings about its estimates `outputs` given every method's `value`, added to
    /// `warnings`, and its methods named in the others' where they concern them.
    fn warn(&self, outputs: &ValueOutputs, value: &Estimates, warnings: &mut Vec<Warning>);
}

/// The importance-sampling estimators (docs/method.md §20).
struct ImportanceFamily;

impl<C: EvaluatedActions> ValueEstimator<C> for ImportanceFamily {
    fn estimate(&self, view: &CandidateView<'_, C>) -> Result<Option<ValueOutputs>> {
        let outputs = importance::importance(
            (view.task, view.log),
            view.policy,
            view.fqe,
            (view.config, view.progress),
        )?;
        Ok(outputs.map(|o| ValueOutputs {
            values: o.values,
            refits: o.refits,
            report: FamilyReport::Importance(o.report),
        }))
    }

    fn warn(&self, outputs: &ValueOutputs, value: &Estimates, warnings: &mut Vec<Warning>) {
        let FamilyReport::Importance(report) = &outputs.report;
        warnings.extend(importance::ess_warning(Some(report), value));
        importance::near_fqe_concern(warnings, value);
    }
}

/// Every member of the family, in the order they run and report.
pub(super) fn value_estimators<C: EvaluatedActions>() -> Vec<Box<dyn ValueEstimator<C>>> {
    vec![Box::new(ImportanceFamily)]
}

/// What the family gave one candidate: each member with its outputs.
pub(super) struct FamilyOutputs<C: EvaluatedActions> {
    members: Vec<(Box<dyn ValueEstimator<C>>, ValueOutputs)>,
}

impl<C: EvaluatedActions> FamilyOutputs<C> {
    /// Every member's estimates for the candidate of `view`.
    ///
    /// # Errors
    /// As [`ValueEstimator::estimate`].
    pub(super) fn estimate(view: &CandidateView<'_, C>) -> Result<Self> {
        let mut members = Vec::new();
        for e in value_estimators::<C>() {
            if let Some(o) = e.estimate(view)? {
                members.push((e, o));
            }
        }
        Ok(FamilyOutputs { members })
    }

    /// No member's estimates (without Q-networks for the doubly robust ones to correct).
    pub(super) fn none() -> Self {
        FamilyOutputs {
            members: Vec::new(),
        }
    }

    /// Every member's values written into `value`; their refits.
    pub(super) fn merge(&self, value: &mut Estimates) -> Vec<(Method, Vec<Scalar>)> {
        let mut refits = Vec::new();
        for (_, o) in &self.members {
            for &(m, v) in &o.values {
                value.insert(m, Some(v));
            }
            refits.extend(o.refits.iter().cloned());
        }
        refits
    }

    /// Every member's warnings (see [`ValueEstimator::warn`]).
    pub(super) fn warn(&self, value: &Estimates, warnings: &mut Vec<Warning>) {
        for (e, o) in &self.members {
            e.warn(o, value, warnings);
        }
    }

    /// The importance-sampling estimators' report, if they ran.
    pub(super) fn importance(&self) -> Option<ImportanceReport> {
        // One member reports it; a second kind of report makes this a match.
        self.members
            .iter()
            .map(|(_, o)| {
                let FamilyReport::Importance(r) = &o.report;
                r.clone()
            })
            .next()
    }
}
