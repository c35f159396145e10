//! A user's log made ready for the estimators: episodes renumbered, FQE's training and
//! validation split, the initial states the policy's value is computed over (all of
//! them, or a seeded subsample of a log with many episodes).

use serde::{Deserialize, Serialize};

use super::EvaluateConfig;
use super::support::StateReference;
use crate::data::behavior::PropensityColumn;
use crate::data::log::{Log, LogActions};
use crate::data::{ActionColumn, Dataset};
use crate::env::Task;
use crate::ope::fqe_split;
use crate::policy::behavior::{BehaviorConfig, BehaviorModel, BehaviorReport, LoggedActions};
use crate::progress::Progress;
use crate::seed::stream;
use crate::{Error, Result, Scalar};

/// The held-out transitions the model-based nets' validation checks read when they are a
/// seeded subsample of the model split's validation episodes (docs/method.md §14): whole
/// episodes, at most [`EvaluateConfig::model_check_transitions`] transitions.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct CheckSubsample {
    /// Transitions the checks read.
    pub used: usize,
    /// Transitions of the validation split they are drawn from.
    pub of: usize,
}

impl CheckSubsample {
    /// `val` itself when it holds at most `config.model_check_transitions` transitions, else
    /// its subsample drawn from the stream `(config.seed, label)`, with what was kept.
    pub(super) fn of<A: ActionColumn>(
        val: Dataset<A>,
        config: &EvaluateConfig,
        label: &str,
    ) -> (Dataset<A>, Option<Self>) {
        let mut rng = stream(config.seed, label);
        match val.episode_subsample(config.model_check_transitions, &mut rng) {
            None => (val, None),
            Some(sub) => {
                let kept = CheckSubsample {
                    used: sub.len(),
                    of: val.len(),
                };
                (sub, Some(kept))
            }
        }
    }
}

/// A checked log ready for fitting: episodes renumbered `0, 1, ...`, FQE's split.
pub struct PreparedLog<A: ActionColumn = Vec<usize>> {
    /// The log's own episode ids, in order (action tables are keyed by them).
    pub(super) original: Vec<usize>,
    /// The renumbered transitions.
    pub(super) data: Dataset<A>,
    /// Row of each episode's first transition.
    pub(super) initial_rows: Vec<usize>,
    /// FQE's training episodes (also the source of SSW's reference set).
    pub(super) train: Dataset<A>,
    /// FQE's validation episodes (the last ones).
    pub(super) val: Dataset<A>,
    /// What the model rollouts' states are measured against, built when first asked for.
    state_reference: std::sync::OnceLock<Option<StateReference>>,
    /// The behavior's log-propensity of each row's action and the column it came from,
    /// when the log carries them.
    pub(super) behavior: Option<(PropensityColumn, Vec<Scalar>)>,
    /// The behavior model fitted to the log when the log carries no propensities, built
    /// when a candidate first needs it (or why it could not be).
    estimated: std::sync::OnceLock<std::result::Result<EstimatedBehavior, String>>,
}

/// How a behavior model reads a part's actions (with the task's number of discrete
/// actions): `EvaluatedActions::logged`.
pub(super) type LoggedOf<A> = for<'d> fn(&'d Dataset<A>, usize) -> LoggedActions<'d>;

/// A behavior model's log-probability of every logged action, and its report.
#[derive(Clone, Debug)]
pub(super) struct EstimatedBehavior {
    pub(super) log_probs: Vec<Scalar>,
    pub(super) report: BehaviorReport,
}

impl<A: LogActions> PreparedLog<A> {
    pub(super) fn new(mut log: Log<A>, config: &EvaluateConfig) -> Result<Self> {
        let original: Vec<usize> = {
            let mut ids = log.data.episode.clone();
            ids.dedup();
            ids
        };
        let initial_rows = log.initial_rows();
        log.renumber_episodes();
        let episodes = initial_rows.len();
        if episodes < 2 {
            return Err(Error::Parse {
                path: log.source.clone(),
                location: "whole file".into(),
                reason: format!(
                    "{episodes} episode(s): fitting needs at least 2 (training and validation)"
                ),
            });
        }
        let val_episodes = ((episodes as Scalar * config.fqe_val_fraction).round() as usize)
            .clamp(1, episodes - 1);
        let (train, val) = fqe_split(&log.data, val_episodes)?;
        let behavior = log.behavior.as_ref().map(|b| (b.column, b.log_values()));
        Ok(PreparedLog {
            behavior,
            estimated: std::sync::OnceLock::new(),
            original,
            data: log.data,
            initial_rows,
            train,
            val,
            state_reference: std::sync::OnceLock::new(),
        })
    }
}

impl<A: ActionColumn> PreparedLog<A> {
    /// What the model rollouts' states are measured against (`None` for a log of one
    /// episode), built on first use and shared by every candidate.
    pub(super) fn state_reference(&self) -> Option<&StateReference> {
        self.state_reference
            .get_or_init(|| StateReference::new(&self.data.states, &self.data.episode))
            .as_ref()
    }

    /// The behavior model fitted to FQE's training split (validated on its validation
    /// split) from the stream `(seed, "evaluate/behavior")`, with its log-probability of
    /// every logged action: fitted on first use and shared by every candidate; `Err`
    /// with why it could not be fitted.
    pub(super) fn estimated_behavior(
        &self,
        (task, logged): (&dyn Task, LoggedOf<A>),
        seed: u64,
        progress: &dyn Progress,
    ) -> &std::result::Result<EstimatedBehavior, String> {
        self.estimated.get_or_init(|| {
            progress.stage("behavior model (for importance sampling)", 1);
            let fit = || -> Result<EstimatedBehavior> {
                let n = task.n_actions();
                let model = BehaviorModel::fit(
                    task.scaler()?,
                    (
                        (&self.train.states, logged(&self.train, n)),
                        (&self.val.states, logged(&self.val, n)),
                    ),
                    &BehaviorConfig::default(),
                    &mut stream(seed, "evaluate/behavior"),
                )?;
                let log_probs = model.log_probs(&self.data.states, logged(&self.data, n))?;
                Ok(EstimatedBehavior {
                    log_probs,
                    report: model.report().clone(),
                })
            };
            let out = fit().map_err(|e| e.to_string());
            progress.advance();
            out
        })
    }

    pub(super) fn episodes(&self) -> usize {
        self.initial_rows.len()
    }

    /// The episodes whose initial states the policy's value is computed over: every one
    /// when the log has at most `cap`, else `cap` of them drawn from the stream
    /// `(seed, "evaluate/value-states")`, in log order (docs/method.md §14).
    pub(super) fn value_episodes(&self, cap: usize, seed: u64) -> Vec<usize> {
        use rand::seq::SliceRandom;
        let mut episodes: Vec<usize> = (0..self.episodes()).collect();
        if episodes.len() > cap {
            episodes.shuffle(&mut stream(seed, "evaluate/value-states"));
            episodes.truncate(cap);
            episodes.sort_unstable();
        }
        episodes
    }
}
