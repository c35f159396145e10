//! The initial-state queries a policy's value is over, with their weights, and what
//! the value's refits and its subsample report read of them.

use super::actions::{ActionDraws, EvaluatedActions};
use super::prepared_log::PreparedLog;
use super::{Estimates, EvalPolicy, EvaluateConfig, ValueStates, action_samples, intervals};
use crate::Result;
use crate::Scalar;
use crate::env::UserTask;
use crate::estimate::{Method, query_medians};
use crate::predictions::Predictions;
use crate::states::{QueryColumn, QuerySet};

/// The initial-state queries the value is over: each used episode's initial state with
/// every action the policy can take there and its probability; and, when those are a
/// subsample, the same queries of every episode (for FQE's value over all of them).
pub(super) struct ValueQueries<C: QueryColumn> {
    pub(super) queries: QuerySet<C>,
    pub(super) weights: Vec<Scalar>,
    /// Per query, its initial state's position among those used.
    pub(super) starts: Vec<usize>,
    /// Initial states used.
    pub(super) episodes: usize,
    /// Every episode's queries and weights, when `queries` are a subsample.
    pub(super) every: Option<(QuerySet<C>, Vec<Scalar>)>,
}

impl<C: EvaluatedActions> ValueQueries<C> {
    pub(super) fn new(
        log: &PreparedLog<C>,
        task: &UserTask,
        policy: &EvalPolicy,
        config: &EvaluateConfig,
    ) -> Result<Self> {
        let used = log.value_episodes(config.value_states, config.seed);
        let draws = ActionDraws {
            samples: action_samples(config, policy),
            seed: config.seed,
            label: "evaluate/initial-actions",
        };
        let initial = C::initial_queries(log, task, policy, &used, draws)?;
        let every = if used.len() < log.episodes() {
            let all: Vec<usize> = (0..log.episodes()).collect();
            let every = C::initial_queries(log, task, policy, &all, draws)?;
            Some((every.queries, every.weights))
        } else {
            None
        };
        Ok(ValueQueries {
            queries: initial.queries,
            weights: initial.weights,
            starts: initial.starts,
            episodes: used.len(),
            every,
        })
    }

    /// What the value's refits read of these queries.
    pub(super) fn refit_inputs(&self) -> intervals::ValueQueryWeights<'_> {
        intervals::ValueQueryWeights {
            weights: &self.weights,
            starts: &self.starts,
            episodes: self.episodes,
        }
    }

    /// These queries followed by the user's `queries`: every query the estimators answer.
    pub(super) fn followed_by(&self, queries: &QuerySet<C>) -> QuerySet<C> {
        let mut all = self.queries.clone();
        all.extend_from(queries);
        all
    }

    /// What the evaluation reports of a subsample: FQE's value over it (in `value`) and
    /// over every initial state (from FQE's predictions there, `fqe_every`).
    pub(super) fn report(
        &self,
        value: &Estimates,
        fqe_every: Option<&Predictions>,
        episodes: usize,
    ) -> Option<ValueStates> {
        let ((_, weights), p) = (self.every.as_ref()?, fqe_every?);
        let medians = query_medians(p);
        let total: Scalar = medians.iter().zip(weights).map(|(q, w)| w * q).sum();
        Some(ValueStates {
            episodes,
            used: self.episodes,
            fqe_subsample: value[Method::Fqe].unwrap_or(Scalar::NAN),
            fqe_all: total / episodes as Scalar,
        })
    }
}
