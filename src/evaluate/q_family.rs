//! The Q-estimators of an evaluation: an open set, one type per member behind
//! [`QEstimator`], listed once in [`q_estimators`] (the paper's pair, FQE then the
//! model-based ensemble). Each fits what every candidate can share once per log
//! ([`QEstimator::fit_shared`]), then gives one candidate its members' predictions on
//! every query set ([`QOutputs`]) and, where it has them, its Q-networks (what SSWPR
//! values a model's rollout states by and the doubly robust estimators correct) or its
//! members' partial rollouts (what SSWPR steps along). What reads them (SSW, PSSW and
//! AVG over all of them, SSWPR over the first with rollouts and the first with
//! networks, BVFT over every member and median, the intervals from every member) does
//! not know how many there are. Adding one is one type beside its fitting and one line
//! in `q_estimates::q_estimators`.

use std::any::Any;

use super::actions::EvaluatedActions;
use super::prepared_log::{CheckSubsample, PreparedLog};
use super::support::StateSupport;
use super::{EvalPolicy, EvaluateConfig};
use crate::Result;
use crate::data::ActionColumn;
use crate::env::UserTask;
use crate::estimate::{BvftQueries, Method, RolloutIndex};
use crate::ope::{
    FittedFqe, ModelPath, RolloutDiagnostics, StopReason, Termination, TerminationRecord,
};
use crate::predictions::Predictions;
use crate::progress::Progress;
use crate::states::{QuerySet, States};

/// What a Q-estimator fits its shared part on: the prepared log and the rollouts' rule.
pub(super) struct LogFit<'a, C: EvaluatedActions> {
    pub(super) task: &'a UserTask,
    pub(super) log: &'a PreparedLog<C>,
    /// How model rollouts end.
    pub(super) rule: Termination,
    pub(super) config: &'a EvaluateConfig,
    /// Whether a candidate may act in any state (what rollouts need); an action table
    /// answers only at the log's own states.
    pub(super) acting: bool,
    pub(super) progress: &'a dyn Progress,
}

/// What a Q-estimator shares across candidates, of its own type (`None`: nothing).
pub(super) type Shared = Option<Box<dyn Any + Send + Sync>>;

/// What a Q-estimator reads of one candidate's evaluation.
pub(super) struct QView<'a, C: EvaluatedActions> {
    pub(super) task: &'a UserTask,
    pub(super) log: &'a PreparedLog<C>,
    pub(super) policy: &'a EvalPolicy,
    /// Every query: the initial-state ones, then the user's.
    pub(super) queries: &'a QuerySet<C>,
    /// Every episode's initial-state queries, when the value is over a subsample of them
    /// (an estimator cheap to evaluate everywhere predicts there too).
    pub(super) every: Option<&'a QuerySet<C>>,
    /// SSW's reference set.
    pub(super) reference: &'a QuerySet<C>,
    /// BVFT's queries, if BVFT runs.
    pub(super) bvft: Option<&'a BvftQueries<C>>,
    pub(super) config: &'a EvaluateConfig,
    pub(super) progress: &'a dyn Progress,
}

/// A model's members' partial rollouts from the queries (SSWPR's steps).
pub(super) struct Rollouts<C: EvaluatedActions> {
    /// `members x queries` partial rollouts.
    pub(super) paths: Vec<Vec<ModelPath<C>>>,
    /// Their flattened states.
    pub(super) index: RolloutIndex<C>,
    /// The model's own members' values at those states, in `index` order.
    pub(super) values: Predictions,
}

/// What the model-based members' rollouts report of one candidate.
pub(super) struct ModelReport {
    /// The members' rollout states from the queries, every
    /// `support::visit_every` steps, member after member.
    pub(super) visited: States,
    pub(super) diagnostics: Vec<RolloutDiagnostics>,
    /// Per member, its learned termination classifier's record.
    pub(super) termination: Vec<Option<TerminationRecord>>,
    /// Per member, per query: the steps of its rollout.
    pub(super) steps: Vec<Vec<usize>>,
    /// The members' held-out checks, when a subsample.
    pub(super) checks: Option<CheckSubsample>,
}

impl ModelReport {
    /// How its rollouts' kept states sit against the states of `log`.
    pub(super) fn rollout_states<A: ActionColumn>(
        &self,
        log: &PreparedLog<A>,
    ) -> Option<StateSupport> {
        log.state_reference()?
            .support(&log.data.states, &self.visited)
    }
}

/// What an estimator reports beside its predictions, in `evaluation.json`'s fields of it.
pub(super) enum QReport {
    /// FQE's members: why and when each stopped (`fqe_stops`).
    Fqe(Vec<(StopReason, usize)>),
    /// The model-based members' rollouts and fits.
    Model(Box<ModelReport>),
}

/// What a Q-estimator gives one candidate.
pub(super) struct QOutputs<C: EvaluatedActions> {
    /// Its method.
    pub(super) method: Method,
    /// Its members' predictions on every query.
    pub(super) tuples: Predictions,
    /// On SSW's reference set.
    pub(super) reference: Predictions,
    /// On every episode's initial-state queries, where it predicts there.
    pub(super) every: Option<Predictions>,
    /// On BVFT's queries, when BVFT runs.
    pub(super) on_bvft: Option<Predictions>,
    /// Its members as Q-networks, where it has them.
    pub(super) networks: Option<FittedFqe>,
    /// Its members' partial rollouts, where it rolls out a model.
    pub(super) rollouts: Option<Rollouts<C>>,
    /// Its report.
    pub(super) report: QReport,
}

/// What a Q-estimator gives one candidate: its outputs, or why it does not run.
pub(super) enum QResult<C: EvaluatedActions> {
    /// It ran.
    Ran(Box<QOutputs<C>>),
    /// It did not, and why (`Evaluation::skipped`).
    Skipped(String),
}

/// One Q-estimator (see the [module documentation](self)).
pub(super) trait QEstimator<C: EvaluatedActions>: Sync {
    /// What it fits on the log for every candidate (`None`: nothing to share).
    ///
    /// # Errors
    /// If a fit fails, naming the member and the step.
    fn fit_shared(&self, at: &LogFit<'_, C>) -> Result<Shared>;

    /// Its estimates for the candidate of `view`, from its `shared` part.
    ///
    /// # Errors
    /// If a fit or a prediction fails, or the shared part is missing where the candidate
    /// needs it.
    fn estimate(
        &self,
        shared: Option<&(dyn Any + Send + Sync)>,
        view: &QView<'_, C>,
    ) -> Result<QResult<C>>;
}
