//! The warnings of an evaluation (docs/method.md §7a): what makes its answer likely
//! wrong, each with its cause, its numbers and the option that addresses it. None fires
//! on a log and task the estimators handle well (the README's example).

use serde::{Deserialize, Serialize};

use super::selection::DIRECT_METHODS;
use super::support::ActionSupport;
use super::{QueryResult, TerminationReport};
use crate::Scalar;
use crate::data::{ActionColumn, Dataset};
use crate::env::TaskSpec;
use crate::env::{Task, UserTask};
use crate::estimate::Method;
use crate::ope::{Termination, TerminationRecord};

/// What a warning is about.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WarningKind {
    /// Reading the inputs changed them (e.g. clamped states).
    Input,
    /// The log's episodes terminate, but model rollouts cannot.
    RolloutsCannotEnd,
    /// An ensemble's members agree (nearly) exactly at most initial states, so SSW's
    /// weight rests on a degenerate spread.
    DegenerateSpread,
    /// Model rollouts from the log's initial states last far longer or shorter than the
    /// logged episodes.
    RolloutLength,
    /// A learned termination model is poor on its validation split.
    PoorTerminationModel,
    /// A side of the spec's `terminate_outside` region lies at or beyond the declared
    /// bounds, so clamped model predictions can never leave the region there.
    UnreachableTermination,
    /// The policy's actions at logged states lie outside the log's action density
    /// there: the models and FQE extrapolate.
    ActionsOutsideLog,
    /// The actor's output before its squash lies far beyond the bounds at most logged
    /// states: its actions are pinned there (a mis-scaled actor).
    SaturatedActions,
    /// FQE and MB differ by more than two estimates within 10% can and by more than
    /// their members explain.
    MethodsDisagree,
    /// FQE's members stopped before their target syncs covered the policy's horizon.
    FqeUnderPropagated,
    /// The importance weights' effective sample size is a small share of the episodes.
    LowEffectiveSampleSize,
}

// The model-based methods are DIRECT_METHODS without its first, FQE.
const _: () = assert!(matches!(DIRECT_METHODS[0], Method::Fqe));

/// The methods weighted by the ensembles' spreads.
const SPREAD_WEIGHTED: [Method; 3] = [Method::Ssw, Method::Sswpr, Method::Pssw];

impl WarningKind {
    /// Its name as `evaluation.json` writes it (`rollout_length`, ...).
    pub fn key(self) -> String {
        serde_json::to_value(self)
            .ok()
            .and_then(|v| v.as_str().map(str::to_string))
            .unwrap_or_default()
    }

    /// The methods whose estimates a warning of this kind concerns (docs/evaluate.md):
    /// changed inputs and the policy's actions every method; the model rollouts' ending
    /// MB and every method built on it; a degenerate spread the spread-weighted ones;
    /// FQE's propagation every method but MB; a disagreement every method but the side
    /// it favours (its own `methods`, this list when it favours neither).
    pub fn methods(self) -> Vec<Method> {
        match self {
            WarningKind::Input
            | WarningKind::ActionsOutsideLog
            | WarningKind::SaturatedActions
            | WarningKind::MethodsDisagree => DIRECT_METHODS.to_vec(),
            // MB alone does not read FQE.
            WarningKind::FqeUnderPropagated => DIRECT_METHODS
                .into_iter()
                .filter(|&m| m != Method::Mb)
                .collect(),
            // Every method but FQE (the first) is the model-based one or built on it.
            WarningKind::RolloutsCannotEnd
            | WarningKind::RolloutLength
            | WarningKind::PoorTerminationModel
            | WarningKind::UnreachableTermination => DIRECT_METHODS[1..].to_vec(),
            WarningKind::DegenerateSpread => SPREAD_WEIGHTED.to_vec(),
            // DR and WDR where the few weights move them off FQE (the warning adds them).
            WarningKind::LowEffectiveSampleSize => Method::IMPORTANCE[..4].to_vec(),
        }
    }
}

/// One warning.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Warning {
    /// What it is about.
    pub kind: WarningKind,
    /// The methods whose estimates it concerns ([`WarningKind::methods`]; empty in
    /// evaluations written before warnings named them).
    #[serde(default)]
    pub methods: Vec<Method>,
    /// The cause and its numbers.
    pub message: String,
    /// What addresses it (an option, a spec field).
    pub remedy: String,
}

impl Warning {
    /// A warning about reading the inputs.
    pub fn input(message: String) -> Self {
        Warning {
            kind: WarningKind::Input,
            methods: WarningKind::Input.methods(),
            message,
            remedy: "check the log against the spec (bounds, flags)".into(),
        }
    }
}

impl std::fmt::Display for Warning {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.message)?;
        if !self.remedy.is_empty() {
            write!(f, " (what to do: {})", self.remedy)?;
        }
        Ok(())
    }
}

/// The sides of `spec`'s `terminate_outside` region that model rollouts cannot cross:
/// predicted states are clamped to the declared bounds, so a region side at or beyond its
/// bound is never left (only under the declared rule: a learned one ignores the region).
pub fn unreachable_termination(spec: &TaskSpec, rule: Termination) -> Option<Warning> {
    let region = spec.terminate_outside.as_ref()?;
    if rule != Termination::Declared {
        return None;
    }
    let mut sides = Vec::new();
    for j in 0..spec.lower.len() {
        if let Some(lo) = region.lower.get(j).copied().flatten()
            && lo <= spec.lower[j]
        {
            sides.push(format!(
                "terminate_outside.lower[{j}] = {lo} <= lower[{j}] = {}",
                spec.lower[j]
            ));
        }
        if let Some(hi) = region.upper.get(j).copied().flatten()
            && hi >= spec.upper[j]
        {
            sides.push(format!(
                "terminate_outside.upper[{j}] = {hi} >= upper[{j}] = {}",
                spec.upper[j]
            ));
        }
    }
    (!sides.is_empty()).then(|| Warning {
        kind: WarningKind::UnreachableTermination,
        methods: WarningKind::UnreachableTermination.methods(),
        message: format!(
            "model predictions are clamped to the declared bounds, so rollouts can never \
             leave the termination region where it reaches them: {}",
            sides.join("; ")
        ),
        remedy: "widen the spec's lower / upper bounds beyond the region (to the largest \
                 values a terminating step logs)"
            .into(),
    })
}

/// The inputs' warnings, then those of the termination rule and of the result.
pub(super) fn all_warnings<A: ActionColumn>(
    inputs: Vec<String>,
    task: &UserTask,
    (data, terminated): (&Dataset<A>, usize),
    (termination, initial): (&TerminationReport, &[QueryResult]),
) -> Vec<Warning> {
    let mut warnings: Vec<Warning> = inputs.into_iter().map(Warning::input).collect();
    warnings.extend(unreachable_termination(task.spec(), termination.rule));
    warnings.extend(result_warnings(
        task,
        (data, terminated),
        termination,
        initial,
    ));
    warnings
}

/// The warnings about the result ([`warnings`]).
fn result_warnings<A: ActionColumn>(
    task: &UserTask,
    (data, terminated): (&Dataset<A>, usize),
    termination: &TerminationReport,
    initial: &[QueryResult],
) -> Vec<Warning> {
    let episodes = data.episode_count();
    // Each Q-estimator's estimate and members' spread at the initial-state queries.
    let spreads: Vec<(&str, Vec<(Scalar, Scalar)>)> = initial
        .first()
        .map_or_else(Vec::new, |q| q.spread.iter().map(|(m, _)| m).collect())
        .into_iter()
        .map(|m| {
            let at = |q: &QueryResult| {
                let estimate = q.estimates.get(m).copied().flatten();
                let spread = q.spread.get(m).copied();
                (
                    estimate.unwrap_or(Scalar::NAN),
                    spread.unwrap_or(Scalar::NAN),
                )
            };
            (m.name(), initial.iter().map(at).collect())
        })
        .collect();
    warnings(&CheckInputs {
        episodes: (episodes, terminated),
        logged_mean_steps: data.len() as Scalar / episodes.max(1) as Scalar,
        termination: termination.rule,
        termination_records: &termination.members,
        rollout_mean_steps: &termination.rollout_mean_steps,
        horizon: task.horizon(),
        spreads: &spreads,
    })
}

/// Members' rollouts of a policy disagree "far" on its episodes' length beyond this
/// factor.
pub const LENGTH_FACTOR: Scalar = 3.0;
/// A spread at most this, relative to `1 + |median|`, counts as (near) zero.
pub const ZERO_SPREAD: Scalar = 1e-6;
/// Share of initial states with a (near) zero spread above which the ensemble counts as
/// degenerate. Members that agree exactly at some states can be right (rollouts that
/// survive to the horizon on a constant reward agree by construction); agreement at
/// nearly every state is what the failure of rollouts that cannot end looks like.
pub const DEGENERATE_SHARE: Scalar = 0.9;
/// A learned termination model with precision or recall below this on a validation
/// split with at least [`MIN_VAL_TERMINATIONS`] terminations is poor.
pub const MIN_PRECISION_RECALL: Scalar = 0.5;
/// Validation terminations needed to judge precision and recall.
pub const MIN_VAL_TERMINATIONS: usize = 5;

/// What the checks read.
#[derive(Clone, Copy, Debug)]
pub struct CheckInputs<'a> {
    /// Logged episodes, and how many of them terminated (not cut by the horizon).
    pub episodes: (usize, usize),
    /// Mean logged episode length.
    pub logged_mean_steps: Scalar,
    /// The termination rule the model-based members used.
    pub termination: Termination,
    /// Per member, its learned termination classifier's record (`None`: no classifier).
    pub termination_records: &'a [Option<TerminationRecord>],
    /// Per member, the mean steps of its rollouts from the initial-state queries.
    pub rollout_mean_steps: &'a [Scalar],
    /// The task's horizon.
    pub horizon: usize,
    /// Per method (`FQE`, `MB`), per initial-state query: (member median, member std).
    pub spreads: &'a [(&'a str, Vec<(Scalar, Scalar)>)],
}

/// Every warning the inputs call for, in a fixed order.
pub fn warnings(c: &CheckInputs<'_>) -> Vec<Warning> {
    let mut out = Vec::new();
    out.extend(cannot_end(c));
    out.extend(degenerate_spreads(c));
    out.extend(rollout_length(c));
    out.extend(poor_termination(c));
    out
}

/// The log terminates but the rollouts cannot: no rule, or a learned rule every member
/// found nothing to learn for.
fn cannot_end(c: &CheckInputs<'_>) -> Option<Warning> {
    let (episodes, terminated) = c.episodes;
    // No model rollouts ran (an action-table policy), or nothing to end.
    if terminated == 0 || c.rollout_mean_steps.is_empty() {
        return None;
    }
    let no_classifier =
        !c.termination_records.is_empty() && c.termination_records.iter().all(Option::is_none);
    let why = match c.termination {
        Termination::None => "with --termination none they end only at the horizon",
        Termination::Learned if no_classifier => {
            "no member's training split holds a termination, so no member learned a rule"
        }
        _ => return None,
    };
    Some(Warning {
        kind: WarningKind::RolloutsCannotEnd,
        methods: WarningKind::RolloutsCannotEnd.methods(),
        message: format!(
            "{terminated} of {episodes} logged episodes terminated, but model rollouts cannot \
             end: {why}; every rollout runs to the horizon ({} steps), so MB, AVG, SSW and \
             SSWPR are likely far off",
            c.horizon
        ),
        remedy: "declare the rule in the spec (goal, terminate_outside, terminate_inside) \
                 or let the members learn it (--termination learned, the default for a \
                 spec without one)"
            .into(),
    })
}

/// If FQE and MB were both within 10% of the truth they would differ by at most about
/// 20% of the larger value (the same share as `methods_disagree`'s).
pub const DISAGREE_SHARE: Scalar = 0.2;

/// Whether `a` and `b` lie more than [`DISAGREE_SHARE`] of the larger magnitude apart
/// (false when either is NaN).
pub fn beyond_share(a: Scalar, b: Scalar) -> bool {
    (a - b).abs() > DISAGREE_SHARE * a.abs().max(b.abs())
}

/// The mean over the initial-state queries of `method`'s member medians, when it ran.
fn mean_estimate(c: &CheckInputs<'_>, method: &str) -> Option<Scalar> {
    let (_, per_query) = c.spreads.iter().find(|(m, _)| *m == method)?;
    let n = per_query.len();
    (n > 0).then(|| per_query.iter().map(|(median, _)| median).sum::<Scalar>() / n as Scalar)
}

/// Whether the spread-weighted combinations' weight decides between values that cannot
/// both be within 10% of the truth: FQE's and MB's mean estimates at the initial states
/// more than [`DISAGREE_SHARE`] of the larger apart. Where they are closer, any weight
/// gives a value between two that may both be right, so a degenerate spread deciding
/// the weight is no sign of a wrong answer.
fn weight_decides(c: &CheckInputs<'_>) -> bool {
    match (mean_estimate(c, "FQE"), mean_estimate(c, "MB")) {
        (Some(fqe), Some(mb)) => beyond_share(fqe, mb) || !(fqe - mb).is_finite(),
        // One method alone: there is no weight to decide.
        _ => false,
    }
}

/// An ensemble whose members agree (nearly) exactly at most initial states, where the
/// weight it decides matters ([`weight_decides`]).
fn degenerate_spreads(c: &CheckInputs<'_>) -> Vec<Warning> {
    if !weight_decides(c) {
        return Vec::new();
    }
    c.spreads
        .iter()
        .filter_map(|(method, per_query)| {
            let n = per_query.len();
            let zero = per_query
                .iter()
                .filter(|(median, std)| *std <= ZERO_SPREAD * (1.0 + median.abs()))
                .count();
            let share = zero as Scalar / n.max(1) as Scalar;
            (n > 0 && share > DEGENERATE_SHARE).then(|| Warning {
                kind: WarningKind::DegenerateSpread,
                methods: WarningKind::DegenerateSpread.methods(),
                message: format!(
                    "the {method} members agree (spread <= {ZERO_SPREAD:e} x (1 + |Q|)) at \
                     {zero} of {n} initial-state queries ({:.0}%): SSW reads a zero spread as \
                     perfect stability, so its weight between FQE and MB, whose values at \
                     the initial states lie more than {:.0}% apart, is decided by a \
                     degenerate ensemble, not by how stable {method} is",
                    100.0 * share,
                    100.0 * DISAGREE_SHARE
                ),
                remedy: if *method == "MB" {
                    "check that model rollouts can end (--termination, the spec's goal and \
                     termination regions): rollouts that all run to the horizon agree exactly; \
                     otherwise compare with --members 10"
                        .into()
                } else {
                    "compare with --members 10 and another --seed".into()
                },
            })
        })
        .collect()
}

/// The members' mean rollout lengths in order, as the extremes and the lengths the
/// ensemble's median rests on: `(min, lower quartile, upper quartile, max)`, the
/// quartiles `sorted[n / 4]` and `sorted[n - 1 - n / 4]` (every member for fewer than
/// four); `None` for fewer than two members.
fn member_lengths(steps: &[Scalar]) -> Option<[Scalar; 4]> {
    let mut sorted = steps.to_vec();
    sorted.sort_by(Scalar::total_cmp);
    let n = sorted.len();
    (n >= 2).then(|| {
        [
            sorted[0],
            sorted[n / 4],
            sorted[n - 1 - n / 4],
            sorted[n - 1],
        ]
    })
}

/// The members' rollouts of this policy from the initial states disagree on how long its
/// episodes last: the upper quartile of the members' mean lengths more than
/// [`LENGTH_FACTOR`] times the lower ([`member_lengths`]). A policy may well last longer
/// or shorter than the behavior did, so the logged episodes' length is no yardstick;
/// members fitted to resamples of the same log that disagree this much about the
/// policy's own episodes say the model does not know when they end. MB takes the
/// members' median at each query, so one member of five that disagrees with the rest
/// does not move it: the quartiles are the members the median rests on.
fn rollout_length(c: &CheckInputs<'_>) -> Option<Warning> {
    let [min, lo, hi, max] = member_lengths(c.rollout_mean_steps)?;
    if lo.is_nan() || lo <= 0.0 || hi <= LENGTH_FACTOR * lo {
        return None;
    }
    Some(Warning {
        kind: WarningKind::RolloutLength,
        methods: WarningKind::RolloutLength.methods(),
        message: format!(
            "the model-based members' rollouts of this policy from the log's initial states \
             last {min:.1} to {max:.1} steps on average by member, their quartiles {lo:.1} \
             and {hi:.1} ({:.1}x apart, more than {LENGTH_FACTOR}x) under the {} \
             termination rule (the logged episodes last {:.1}): the members MB's median \
             rests on disagree about when the policy's episodes end",
            hi / lo,
            c.termination,
            c.logged_mean_steps
        ),
        remedy: "declare the rule in the spec (goal, terminate_outside, terminate_inside), or \
                 log more episodes that end where this policy goes; compare --termination \
                 learned and --termination none"
            .into(),
    })
}

/// A learned termination model that is poor on its validation split.
fn poor_termination(c: &CheckInputs<'_>) -> Option<Warning> {
    let mut poor = Vec::new();
    for (m, r) in c.termination_records.iter().enumerate() {
        let Some(r) = r else { continue };
        let pct = |v: Option<Scalar>| v.map_or("-".to_string(), |v| format!("{:.0}%", 100.0 * v));
        let judged = r.val.1 >= MIN_VAL_TERMINATIONS;
        let low = |v: Option<Scalar>| v.is_none_or(|v| v < MIN_PRECISION_RECALL);
        let bad =
            r.val_log_loss >= r.base_log_loss || (judged && (low(r.precision) || low(r.recall)));
        if bad {
            poor.push(format!(
                "member {m}: log loss {:.4} (base rate's {:.4}), precision {}, recall {} on \
                 {} validation terminations",
                r.val_log_loss,
                r.base_log_loss,
                pct(r.precision),
                pct(r.recall),
                r.val.1
            ));
        }
    }
    (!poor.is_empty()).then(|| Warning {
        kind: WarningKind::PoorTerminationModel,
        methods: WarningKind::PoorTerminationModel.methods(),
        message: format!(
            "the learned termination model is poor on its validation split for {} of {} \
             members ({}): model rollouts end at the wrong steps",
            poor.len(),
            c.termination_records.len(),
            poor.join("; ")
        ),
        remedy: "declare the rule in the spec (goal, terminate_outside, terminate_inside), or \
                 log more terminated episodes; compare --termination none"
            .into(),
    })
}

/// Share of the checked states beyond which the policy's actions outside the log's
/// action density make a warning: twice the 5% a policy acting as the behavior did
/// scores by construction ([`support`](super::support)).
pub const OUTSIDE_LOG_SHARE: Scalar = 0.1;

/// Share of the checked states beyond which a pinned actor makes a warning.
pub const SATURATED_SHARE: Scalar = 0.5;

/// A pre-squash output beyond this (tanh's input, or half-widths from the box's centre
/// for a clip) pins the action at a bound: tanh(3) = 0.995, its slope there 1% of its
/// slope at 0; a clipped actor asks for three times the box's half-width.
pub const PINNED_DRIVE: Scalar = 3.0;

/// The warnings about a continuous policy's actions at logged states: outside the log's
/// action density at more than [`OUTSIDE_LOG_SHARE`] of the checked states (`support`),
/// and, for an actor that shows its output before the squash (`pre_squash`, row-major
/// `states x dim`), pinned beyond [`PINNED_DRIVE`] on some dimension at more than
/// [`SATURATED_SHARE`] of them. A controller that only reaches the bounds (a clip by
/// design, or a program, which shows actions only) raises no saturation warning: the
/// support warning says whether the log holds such actions.
pub(super) fn continuous_action_warnings(
    support: Option<&ActionSupport>,
    (pre_squash, dim): (Option<&[Scalar]>, usize),
) -> Vec<Warning> {
    let mut warnings = Vec::new();
    if let Some(s) = support.filter(|s| s.share() > OUTSIDE_LOG_SHARE) {
        warnings.push(Warning {
            kind: WarningKind::ActionsOutsideLog,
            methods: WarningKind::ActionsOutsideLog.methods(),
            message: format!(
                "at {} of {} checked logged states ({:.0}%) the policy's action is farther \
                 from the actions logged at the {} nearest states than {:.0}% of the logged \
                 actions are ({:.3} of the log's standard deviations; a policy acting as \
                 the behavior did is outside at about {:.0}% of states): there the models \
                 and FQE extrapolate to actions the log does not hold",
                s.outside,
                s.checked,
                100.0 * s.share(),
                super::support::NEIGHBOURS,
                100.0 * super::support::REFERENCE_QUANTILE,
                s.threshold,
                100.0 * (1.0 - super::support::REFERENCE_QUANTILE),
            ),
            remedy: "log data whose actions cover the policy's (e.g. a noisier behavior \
                     policy), or read MB and FQE there as extrapolations"
                .into(),
        });
    }
    if let Some(raw) = pre_squash.filter(|_| dim > 0) {
        let n = raw.len() / dim;
        let pinned = raw
            .chunks_exact(dim)
            .filter(|row| row.iter().any(|x| x.abs() > PINNED_DRIVE))
            .count();
        if n > 0 && pinned as Scalar / n as Scalar > SATURATED_SHARE {
            warnings.push(Warning {
                kind: WarningKind::SaturatedActions,
                methods: WarningKind::SaturatedActions.methods(),
                message: format!(
                    "at {pinned} of {n} checked logged states the actor's output before its \
                     squash lies beyond {PINNED_DRIVE} on some dimension (tanh's input, or \
                     half-widths of the box for a clip), so its action is pinned at a bound \
                     whatever the state: an actor scaled to other bounds than the spec's, \
                     or one trained to saturate"
                ),
                remedy: "check the actor's output (tanh scaled to the bounds, or clipped) \
                         against the spec's action_low and action_high"
                    .into(),
            });
        }
    }
    warnings
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(
        val: (usize, usize),
        loss: (Scalar, Scalar),
        pr: (Scalar, Scalar),
    ) -> TerminationRecord {
        TerminationRecord {
            train: (1000, 50),
            val,
            steps: 1000,
            val_curve: vec![loss.0],
            val_log_loss: loss.0,
            base_log_loss: loss.1,
            precision: Some(pr.0),
            recall: Some(pr.1),
        }
    }

    fn inputs<'a>(
        records: &'a [Option<TerminationRecord>],
        lengths: &'a [Scalar],
        spreads: &'a [(&'a str, Vec<(Scalar, Scalar)>)],
    ) -> CheckInputs<'a> {
        CheckInputs {
            episodes: (100, 90),
            logged_mean_steps: 50.0,
            termination: Termination::Learned,
            termination_records: records,
            rollout_mean_steps: lengths,
            horizon: 200,
            spreads,
        }
    }

    #[test]
    fn a_region_side_at_the_bounds_is_unreachable() {
        let spec = |outside: &str| {
            let text = format!(
                r#"{{"gamma": 0.9, "horizon": 5, "n_actions": 2, "lower": [-1, -2], "upper": [1, 2],
                    "terminate_outside": {outside}}}"#
            );
            TaskSpec::parse(text.as_bytes(), "spec").unwrap()
        };
        let inside = spec(r#"{"lower": [-0.5, null], "upper": [0.5, null]}"#);
        assert!(unreachable_termination(&inside, Termination::Declared).is_none());
        let at = spec(r#"{"lower": [-1, null], "upper": [0.5, 3]}"#);
        let w = unreachable_termination(&at, Termination::Declared).unwrap();
        assert_eq!(w.kind, WarningKind::UnreachableTermination);
        assert!(w.message.contains("lower[0] = -1") && w.message.contains("upper[1] = 3"));
        assert!(unreachable_termination(&at, Termination::Learned).is_none());
    }

    #[test]
    fn a_good_learned_rule_raises_nothing() {
        let records = [Some(record((500, 20), (0.01, 0.2), (0.95, 0.9)))];
        let spreads = [("MB", vec![(10.0, 1.0); 10])];
        assert!(warnings(&inputs(&records, &[60.0], &spreads)).is_empty());
    }

    #[test]
    fn a_poor_classifier_is_named_with_its_numbers() {
        // Recall 30% on 20 validation terminations; a loss above the base rate's.
        for r in [
            record((500, 20), (0.01, 0.2), (0.95, 0.3)),
            record((500, 2), (0.3, 0.2), (1.0, 1.0)),
        ] {
            let records = [None, Some(r)];
            let w = warnings(&inputs(&records, &[60.0], &[]));
            assert_eq!(w.len(), 1, "{w:?}");
            assert_eq!(w[0].kind, WarningKind::PoorTerminationModel);
            assert!(w[0].message.contains("member 1") && w[0].message.contains("1 of 2"));
        }
        // Too few validation terminations to judge precision and recall.
        let records = [Some(record((500, 2), (0.01, 0.2), (0.0, 0.0)))];
        assert!(warnings(&inputs(&records, &[], &[])).is_empty());
    }

    #[test]
    fn spreads_and_lengths_fire_at_their_thresholds() {
        let mostly_zero: Vec<(Scalar, Scalar)> = (0..10)
            .map(|i| (100.0, if i < 9 { 0.0 } else { 1.0 }))
            .collect();
        let all_zero = vec![(100.0, 1e-5); 10];
        let mb_at = |v: Scalar| vec![(v, 1.0); 10];
        let at_90 = [("FQE", mb_at(70.0)), ("MB", mostly_zero)];
        assert!(
            warnings(&inputs(&[], &[], &at_90)).is_empty(),
            "90% is not above 90%"
        );
        // FQE's members agree everywhere; MB's value 30% below: the weight decides.
        let w = warnings(&inputs(
            &[],
            &[],
            &[("FQE", all_zero.clone()), ("MB", mb_at(70.0))],
        ));
        assert_eq!(w.len(), 1);
        assert_eq!(w[0].kind, WarningKind::DegenerateSpread);
        assert!(
            w[0].message.contains("more than 20% apart"),
            "{}",
            w[0].message
        );
        // 15% apart, both may be right; and FQE alone has no weight to decide.
        for spreads in [
            &[("FQE", all_zero.clone()), ("MB", mb_at(85.0))][..],
            &[("FQE", all_zero.clone())][..],
        ] {
            assert!(
                warnings(&inputs(&[], &[], spreads)).is_empty(),
                "{spreads:?}"
            );
        }
        // The members' lengths against each other, whatever the log's 50 steps.
        for (lengths, fires) in [
            (&[150.0][..], false),
            (&[150.0, 50.0], false),
            (&[151.0, 50.0, 60.0], true),
            (&[5.0, 16.0], true),
            (&[180.0, 190.0], false),
            // One member of five apart from the rest: the median does not follow it.
            (&[85.0, 99.0, 103.0, 104.0, 428.0], false),
            (&[79.0, 776.0, 863.0, 886.0, 893.0], false),
            // The quartiles themselves apart.
            (&[50.0, 55.0, 200.0, 210.0, 220.0], true),
        ] {
            let w = warnings(&inputs(&[], lengths, &[]));
            assert_eq!(
                w.iter().any(|w| w.kind == WarningKind::RolloutLength),
                fires,
                "{lengths:?}"
            );
        }
    }

    #[test]
    fn rollouts_that_cannot_end_fire_only_when_the_log_terminates() {
        let mut c = inputs(&[], &[60.0], &[]);
        c.termination = Termination::None;
        assert_eq!(warnings(&c)[0].kind, WarningKind::RolloutsCannotEnd);
        // A learned rule no member could fit.
        c.termination = Termination::Learned;
        let none = [None, None];
        c.termination_records = &none;
        assert_eq!(warnings(&c)[0].kind, WarningKind::RolloutsCannotEnd);
        c.episodes = (100, 0);
        c.termination = Termination::None;
        assert!(warnings(&c).is_empty());
        c.episodes = (100, 90);
        c.termination = Termination::Declared;
        assert!(warnings(&c).is_empty());
        // No model rollouts (an action-table policy): nothing to warn about.
        c.termination = Termination::None;
        c.rollout_mean_steps = &[];
        assert!(warnings(&c).is_empty());
    }

    #[test]
    fn actions_outside_the_density_or_pinned_before_the_squash_warn_and_others_do_not() {
        let support = |outside| ActionSupport {
            checked: 100,
            outside,
            threshold: 0.2,
        };
        // 10% outside is what the threshold allows; no pre-squash output (a program).
        assert!(continuous_action_warnings(Some(&support(10)), (None, 1)).is_empty());
        let w = continuous_action_warnings(Some(&support(11)), (None, 1));
        assert_eq!(w.len(), 1);
        assert_eq!(w[0].kind, WarningKind::ActionsOutsideLog);
        assert!(w[0].message.contains("11 of 100"), "{}", w[0].message);
        // Two dimensions, four states: three pinned on some dimension, one saturating
        // gently (2.9 < 3), so 3 of 4 > half.
        let raw = [0.0, 3.5, -4.0, 0.0, 2.9, 2.9, 10.0, 10.0];
        let w = continuous_action_warnings(None, (Some(&raw[..]), 2));
        assert_eq!(w.len(), 1);
        assert_eq!(w[0].kind, WarningKind::SaturatedActions);
        assert!(w[0].message.contains("3 of 4"), "{}", w[0].message);
        // Half pinned is not more than half.
        let raw = [0.0, 3.5, -3.5, 0.0];
        assert!(continuous_action_warnings(None, (Some(&raw[..]), 1)).is_empty());
    }
}
