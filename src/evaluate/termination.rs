//! How an evaluation's model rollouts end: the rule chosen (declared by the spec,
//! learned from the log's terminations, or none) with its reason, and what the
//! evaluation reports of it.

use serde::{Deserialize, Serialize};

use super::q_family::ModelReport;
use crate::data::{ActionColumn, Dataset};
use crate::env::UserTask;
use crate::ope::{Termination, TerminationRecord, logged_termination};
use crate::{Error, Result, Scalar};

/// The termination rule of an evaluation's model rollouts.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TerminationReport {
    /// The rule.
    pub rule: Termination,
    /// Why it was chosen.
    pub reason: String,
    /// Per model-based member, its learned classifier's fit and validation (`None`
    /// without a classifier).
    pub members: Vec<Option<TerminationRecord>>,
    /// Per model-based member, the mean steps of its rollouts from the initial-state
    /// queries (empty when the model-based side was skipped).
    pub rollout_mean_steps: Vec<Scalar>,
}

/// The termination rule of the model rollouts: `asked`, or (for `None`) the spec's
/// declared rule if it has one, else a learned one if the log has terminations, else
/// none; with the reason.
///
/// # Errors
/// If the declared rule is asked for a spec without one, or a learned one for a log
/// without terminations.
pub(super) fn choose_termination(
    asked: Option<Termination>,
    task: &UserTask,
    (terminated, episodes): (usize, usize),
) -> Result<(Termination, String)> {
    let declared = task.spec().declares_termination();
    match asked {
        Some(Termination::Declared) if !declared => Err(Error::config(
            "termination",
            "declared: the spec declares no rule (goal, terminate_outside, terminate_inside)",
        )),
        Some(Termination::Learned) if terminated == 0 => Err(Error::config(
            "termination",
            format!(
                "learned: none of the log's {episodes} episodes terminated (a `done` or \
                 `terminated` before the horizon), so there is nothing to learn from"
            ),
        )),
        Some(rule) => Ok((rule, format!("asked for with --termination {rule}"))),
        None if declared => Ok((
            Termination::Declared,
            "the spec declares the rule (goal, terminate_outside or terminate_inside)".into(),
        )),
        None if terminated > 0 => Ok((
            Termination::Learned,
            format!(
                "the spec declares no rule and {terminated} of the log's {episodes} episodes \
                 terminated: each member learns when episodes end"
            ),
        )),
        None => Ok((
            Termination::None,
            format!(
                "the spec declares no rule and none of the log's {episodes} episodes \
                 terminated: rollouts end at the horizon"
            ),
        )),
    }
}

/// How many of the log's episodes terminated (a logged termination, not the horizon).
pub(super) fn terminated_episodes<A: ActionColumn>(task: &UserTask, data: &Dataset<A>) -> usize {
    (0..data.len())
        .filter(|&i| logged_termination(&data.step(i), task))
        .count()
}

/// What the rollouts' ending is recorded as: the rule and its reason, each member's
/// learned classifier and the mean steps of its rollouts from the `n_init` initial states.
pub(super) fn termination_report(
    (rule, reason): (Termination, String),
    mb: Option<&ModelReport>,
    n_init: usize,
) -> TerminationReport {
    TerminationReport {
        rule,
        reason,
        members: mb.map_or_else(Vec::new, |m| m.termination.clone()),
        rollout_mean_steps: mb.map_or_else(Vec::new, |m| mean_steps(&m.steps, n_init)),
    }
}

/// Per member, the mean of its rollouts' steps over the first `n` tuples.
pub(super) fn mean_steps(steps: &[Vec<usize>], n: usize) -> Vec<Scalar> {
    steps
        .iter()
        .map(|s| {
            let s = &s[..n.min(s.len())];
            s.iter().sum::<usize>() as Scalar / s.len().max(1) as Scalar
        })
        .collect()
}
