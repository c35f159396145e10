//! The importance-sampling family in an evaluation (docs/method.md §20): where the log
//! carries the behavior's propensities, the candidate's probability (or density) of each
//! logged action gives the ratios [`crate::ope::importance`] weighs the logged rewards by,
//! and FQE's Q gives the doubly robust pair their `Q(s_t, a_t)` and `V(s_t)`. This module
//! gathers those inputs, runs the six estimators, and reports the weights' effective
//! sample size with its warning.

use serde::{Deserialize, Serialize};

use super::actions::{ActionDraws, EvaluatedActions};
use super::checks::Warning;
use super::prepared_log::PreparedLog;
use super::{EvalPolicy, EvaluateConfig, WarningKind, action_samples};
use crate::combine::stats::query_medians;
use crate::env::{Task, UserTask};
use crate::estimate::{Method, MethodMap};
use crate::ope::FittedFqe;
use crate::ope::Perturbation;
use crate::ope::importance::{DrTerms, IsLog};
use crate::policy::behavior::{BehaviorReport, BehaviorSource};
use crate::progress::Progress;
use crate::seed::Streams;
use crate::states::Queries;
use crate::{Result, Scalar};
use rand::RngExt;

/// [`ImportanceReport::behavior`] for propensities from a fitted behavior model.
pub const ESTIMATED: &str = "estimated";

/// The effective sample size, as a share of the log's episodes, below which an evaluation
/// warns that the importance weights rest on few episodes (docs/method.md §20).
pub const ESS_WARN_SHARE: Scalar = 0.1;

/// What the importance-sampling family saw of one candidate on the log.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ImportanceReport {
    /// The log's column the behavior's propensities came from (`behavior_prob`, ...), or
    /// `estimated` for a behavior model fitted to the log.
    pub behavior: String,
    /// The fitted behavior model's held-out likelihood and calibration, when estimated.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub behavior_model: Option<BehaviorReport>,
    /// Episodes the estimates are over (every episode of the log).
    pub episodes: usize,
    /// Why the family has no estimate for this candidate, if it has none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub skipped: Option<String>,
    /// The trajectory weights' effective sample size, `(sum rho)^2 / sum rho^2`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub effective_sample_size: Option<Scalar>,
    /// The largest trajectory weight's share of their sum.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_weight_share: Option<Scalar>,
    /// Episodes whose weight is 0 (the candidate never takes one of its logged actions).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub zero_weight_episodes: Option<usize>,
    /// With `importance_clip`, the logged steps whose ratio was clipped.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clipped_steps: Option<usize>,
    /// Estimators of the family that gave no value, each with why.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub failed: Vec<(Method, String)>,
}

/// The family's values and report for one candidate.
pub(super) struct ImportanceOutputs {
    /// Each estimator's value, where it has one.
    pub(super) values: Vec<(Method, Scalar)>,
    /// Each estimator's values on the bootstrap refits (empty without a bootstrap
    /// perturbation): what its interval is from.
    pub(super) refits: Vec<(Method, Vec<Scalar>)>,
    /// What the evaluation reports.
    pub(super) report: ImportanceReport,
}

/// The importance-sampling family for `policy` on `log`, when the log carries
/// propensities (`None` otherwise); `fqe` gives the doubly robust estimators their Q.
///
/// # Errors
/// If the policy or FQE's prediction fails.
pub(super) fn importance<C: EvaluatedActions>(
    (task, log): (&UserTask, &PreparedLog<C>),
    policy: &EvalPolicy,
    fqe: &FittedFqe,
    (config, progress): (&EvaluateConfig, &dyn Progress),
) -> Result<Option<ImportanceOutputs>> {
    let given = log.behavior.as_ref();
    if given.is_none() && config.behavior == BehaviorSource::LogOnly {
        return Ok(None);
    }
    let mut report = ImportanceReport {
        behavior: given.map_or(ESTIMATED, |(c, _)| c.name()).to_string(),
        behavior_model: None,
        episodes: log.episodes(),
        skipped: None,
        effective_sample_size: None,
        max_weight_share: None,
        zero_weight_episodes: None,
        clipped_steps: None,
        failed: Vec::new(),
    };
    let skip = |mut report: ImportanceReport, why: String| {
        report.skipped = Some(why);
        Ok(Some(ImportanceOutputs {
            values: Vec::new(),
            refits: Vec::new(),
            report,
        }))
    };
    let target = match C::logged_log_probs(&log.data, policy)? {
        Ok(t) => t,
        Err(why) => return skip(report, why),
    };
    let behavior: &[Scalar] = match given {
        Some((_, b)) => b,
        None => match log.estimated_behavior((task, C::logged), config.seed, progress) {
            Ok(e) => {
                report.behavior_model = Some(e.report.clone());
                &e.log_probs
            }
            Err(why) => return skip(report, format!("the behavior model failed: {why}")),
        },
    };
    let mut ratios = match ratios(&target, behavior) {
        Ok(r) => r,
        Err(why) => return skip(report, why),
    };
    if let Some(c) = config.importance_clip {
        report.clipped_steps = Some(ratios.iter().filter(|&&w| w > c).count());
        ratios.iter_mut().for_each(|w| *w = w.min(c));
    }
    let is_log = IsLog::new(
        log.data.rewards.clone(),
        ratios,
        &log.initial_rows,
        task.spec().gamma,
    )?;
    describe_weights(&is_log, &mut report);
    let dr = dr_terms((task, log), policy, fqe, config)?;
    let mut values = Vec::new();
    for m in Method::IMPORTANCE {
        match estimate(&is_log, m, (&dr.q, &dr.v)) {
            Ok(x) => values.push((m, x)),
            Err(e) => report.failed.push((m, e.to_string())),
        }
    }
    let refits = if config.perturbation == Perturbation::Bootstrap && dr.members.len() > 1 {
        refit_values(&is_log, &dr, &values, config.seed)?
    } else {
        Vec::new()
    };
    Ok(Some(ImportanceOutputs {
        values,
        refits,
        report,
    }))
}

/// Each step's ratio `exp(log pi_e - log pi_b)`, or why one is not finite.
fn ratios(target: &[Scalar], behavior: &[Scalar]) -> std::result::Result<Vec<Scalar>, String> {
    let ratios: Vec<Scalar> = target
        .iter()
        .zip(behavior)
        .map(|(e, b)| (e - b).exp())
        .collect();
    match ratios.iter().position(|w| !w.is_finite()) {
        None => Ok(ratios),
        Some(i) => Err(format!(
            "the ratio of the candidate's to the behavior's probability overflows at \
             logged row {i} (log-ratio {:.1})",
            target[i] - behavior[i]
        )),
    }
}

/// The trajectory weights' effective sample size, largest share and zero count, into
/// `report`.
fn describe_weights(is_log: &IsLog, report: &mut ImportanceReport) {
    let finals = is_log.final_weights();
    let total: Scalar = finals.iter().sum();
    report.effective_sample_size = Some(is_log.effective_sample_size());
    report.max_weight_share =
        (total > 0.0).then(|| finals.iter().copied().fold(0.0, Scalar::max) / total);
    report.zero_weight_episodes = Some(finals.iter().filter(|&&w| w == 0.0).count());
}

/// Method `m`'s value on `log` with FQE's `Q(s_t, a_t)` and `V(s_t)` per step `(q, v)`
/// (read only by the doubly robust pair).
fn estimate(log: &IsLog, m: Method, (q, v): (&[Scalar], &[Scalar])) -> Result<Scalar> {
    let which = m
        .importance()
        .ok_or_else(|| crate::Error::input("importance sampling", format!("{m} is not one")))?;
    log.estimate(which, which.needs_q().then_some(DrTerms { q, v }))
}

/// Each estimator's values on the refits: refit `b` reads a resample of the log's
/// episodes (as many, with replacement, from the stream `(seed,
/// "evaluate/interval/importance-episodes")`, item `b`) and, for the doubly robust pair,
/// FQE member `b`'s Q in place of the median (under a bootstrap perturbation member `b`
/// is itself a refit). An estimator without a value on some refit gets no refits.
fn refit_values(
    log: &IsLog,
    dr: &DrInputs,
    values: &[(Method, Scalar)],
    seed: u64,
) -> Result<Vec<(Method, Vec<Scalar>)>> {
    let streams = Streams::new(seed, "evaluate/interval/importance-episodes");
    let n = log.episodes();
    let mut out: Vec<(Method, Option<Vec<Scalar>>)> =
        values.iter().map(|&(m, _)| (m, Some(Vec::new()))).collect();
    for (b, member) in dr.members.iter().enumerate() {
        let mut rng = streams.item(b);
        let mut counts = vec![0; n];
        for _ in 0..n {
            counts[rng.random_range(0..n)] += 1;
        }
        let (resampled, rows) = log.resample(&counts)?;
        let q: Vec<Scalar> = rows.iter().map(|&r| member.0[r]).collect();
        let v: Vec<Scalar> = rows.iter().map(|&r| member.1[r]).collect();
        for (m, refits) in &mut out {
            match (refits.as_mut(), estimate(&resampled, *m, (&q, &v))) {
                (Some(r), Ok(x)) => r.push(x),
                _ => *refits = None,
            }
        }
    }
    Ok(out
        .into_iter()
        .filter_map(|(m, r)| r.map(|r| (m, r)))
        .collect())
}

/// What the doubly robust pair read of FQE at every logged step: the medians' `Q(s_t,
/// a_t)` and `V(s_t)`, and each member's.
struct DrInputs {
    q: Vec<Scalar>,
    v: Vec<Scalar>,
    /// Per member, its `(Q, V)` per step.
    members: Vec<(Vec<Scalar>, Vec<Scalar>)>,
}

/// FQE's `Q(s_t, a_t)` at every logged step and `V(s_t)`, its mean over the policy's
/// actions at `s_t` (every action weighted by its probability, or `K` draws from the
/// streams `(seed, "evaluate/dr-actions/...")`), for the median and each member.
fn dr_terms<C: EvaluatedActions>(
    (task, log): (&UserTask, &PreparedLog<C>),
    policy: &EvalPolicy,
    fqe: &FittedFqe,
    config: &EvaluateConfig,
) -> Result<DrInputs> {
    let space = task.action_space();
    let logged: Queries<'_, C> = Queries {
        states: &log.data.states,
        actions: log.data.actions.rows(),
    };
    // Each logged step at its own step, for an FQE that reads it (docs/method.md §14.24).
    let q_all = fqe.predict_in_at(logged, space, Some(&log.data.t))?;
    let rows: Vec<usize> = (0..log.data.len()).collect();
    let draws = ActionDraws {
        samples: action_samples(config, policy),
        seed: config.seed,
        label: "evaluate/dr-actions",
    };
    let at = C::state_queries(&log.data, task as &dyn Task, policy, &rows, draws)?;
    let steps: Vec<usize> = at.starts.iter().map(|&s| log.data.t[s]).collect();
    let on = fqe.predict_in_at(at.queries.queries(), space, Some(&steps))?;
    let mean_over_actions = |value: &dyn Fn(usize) -> Scalar| {
        let mut v = vec![0.0; rows.len()];
        for (i, (&s, w)) in at.starts.iter().zip(&at.weights).enumerate() {
            v[s] += w * value(i);
        }
        v
    };
    let medians = query_medians(&on);
    let members = (0..on.members())
        .map(|b| {
            let q = (0..rows.len()).map(|r| q_all.get(b, r)).collect();
            (q, mean_over_actions(&|i| on.get(b, i)))
        })
        .collect();
    Ok(DrInputs {
        q: query_medians(&q_all),
        v: mean_over_actions(&|i| medians[i]),
        members,
    })
}

/// How far (a share of FQE's value) a doubly robust estimate may sit from FQE's, whose
/// `V(s_0)` it corrects, before a low effective sample size concerns it too: the 10% an
/// estimate is judged by (docs/method.md §20).
pub const DR_CORRECTION_SHARE: Scalar = 0.1;

/// Each warning that concerns FQE concerns DR and WDR too where they sit within
/// [`DR_CORRECTION_SHARE`] of FQE's value (`value`): their correction then leaves FQE's
/// `V(s_0)` nearly as it was, and with it FQE's error (docs/method.md §20).
pub(super) fn near_fqe_concern(warnings: &mut [Warning], value: &MethodMap<Option<Scalar>>) {
    let Some(f) = value.get(Method::Fqe).copied().flatten() else {
        return;
    };
    let near: Vec<Method> = [Method::Dr, Method::Wdr]
        .into_iter()
        .filter(|&m| {
            value
                .get(m)
                .copied()
                .flatten()
                .is_some_and(|dr| (dr - f).abs() <= DR_CORRECTION_SHARE * f.abs())
        })
        .collect();
    for w in warnings
        .iter_mut()
        .filter(|w| w.methods.contains(&Method::Fqe))
    {
        for &m in &near {
            if !w.methods.contains(&m) {
                w.methods.push(m);
            }
        }
    }
}

/// The warning when the trajectory weights' effective sample size is below
/// [`ESS_WARN_SHARE`] of the episodes (none without the family's `report`). It concerns IS, WIS, PDIS and WPDIS, and DR or WDR
/// where the weights' correction moves it more than [`DR_CORRECTION_SHARE`] of FQE's
/// value (`value`) away from it: a correction carried by so few episodes is their noise.
pub(super) fn ess_warning(
    report: Option<&ImportanceReport>,
    value: &MethodMap<Option<Scalar>>,
) -> Option<Warning> {
    let report = report?;
    let ess = report.effective_sample_size?;
    let n = report.episodes as Scalar;
    if ess >= ESS_WARN_SHARE * n {
        return None;
    }
    let mut methods = WarningKind::LowEffectiveSampleSize.methods();
    let fqe = value.get(Method::Fqe).copied().flatten();
    let mut moved = Vec::new();
    for m in [Method::Dr, Method::Wdr] {
        if let (Some(dr), Some(f)) = (value.get(m).copied().flatten(), fqe)
            && (dr - f).abs() > DR_CORRECTION_SHARE * f.abs()
        {
            methods.push(m);
            moved.push(format!("{m} {dr:.3} against FQE's {f:.3}"));
        }
    }
    let dr_note = if moved.is_empty() {
        "DR and WDR stay near FQE's value, which they correct".to_string()
    } else {
        format!(
            "so are the doubly robust ones the few weights move off FQE's value ({})",
            moved.join(", ")
        )
    };
    Some(Warning {
        kind: WarningKind::LowEffectiveSampleSize,
        methods,
        message: format!(
            "the importance weights rest on few episodes: effective sample size {ess:.1} of \
             {} episodes ({:.1}%, below {:.0}%){}; IS, WIS, PDIS and WPDIS are likely far \
             off, {dr_note}",
            report.episodes,
            100.0 * ess / n.max(1.0),
            100.0 * ESS_WARN_SHARE,
            report.max_weight_share.map_or_else(
                || ", every weight 0".to_string(),
                |s| format!(", the largest weight {:.0}% of their sum", 100.0 * s)
            )
        ),
        remedy: "read FQE, MB or their combinations instead; a candidate closer to the \
                 behavior, or a log from a behavior that explores more, gives the family \
                 more episodes"
            .into(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report(ess: Scalar, episodes: usize) -> ImportanceReport {
        ImportanceReport {
            behavior: ESTIMATED.into(),
            behavior_model: None,
            episodes,
            skipped: None,
            effective_sample_size: Some(ess),
            max_weight_share: Some(0.9),
            zero_weight_episodes: Some(0),
            clipped_steps: None,
            failed: Vec::new(),
        }
    }

    /// FQE at 10, DR far from it (30), WDR near it (10.5).
    fn dr_far_wdr_near() -> MethodMap<Option<Scalar>> {
        [
            (Method::Fqe, Some(10.0)),
            (Method::Dr, Some(30.0)),
            (Method::Wdr, Some(10.5)),
        ]
        .into_iter()
        .collect()
    }

    /// A warning about FQE concerns the doubly robust estimates that stay near FQE's
    /// value, and no other warning gains them.
    #[test]
    fn fqes_warnings_concern_the_doubly_robust_estimates_near_it() {
        let value = dr_far_wdr_near();
        let warning = |methods: Vec<Method>| Warning {
            kind: WarningKind::FqeUnderPropagated,
            methods,
            message: String::new(),
            remedy: String::new(),
        };
        let mut w = vec![
            warning(vec![Method::Fqe, Method::Ssw]),
            warning(vec![Method::Mb]),
        ];
        near_fqe_concern(&mut w, &value);
        assert_eq!(w[0].methods, [Method::Fqe, Method::Ssw, Method::Wdr]);
        assert_eq!(w[1].methods, [Method::Mb]);
    }

    /// Below 10% of the episodes the warning concerns the four weighted estimators, and
    /// the doubly robust ones only where they sit more than 10% off FQE's value.
    #[test]
    fn the_ess_warning_concerns_dr_only_where_its_correction_moves_it() {
        let value = dr_far_wdr_near();
        let w = ess_warning(Some(&report(5.0, 100)), &value).expect("5 of 100 episodes");
        let mut want = Method::IMPORTANCE[..4].to_vec();
        want.push(Method::Dr);
        assert_eq!(w.methods, want);
        assert!(
            w.message.contains("DR 30.000 against FQE's 10.000"),
            "{}",
            w.message
        );
        assert!(ess_warning(Some(&report(10.0, 100)), &value).is_none());
        assert!(ess_warning(None, &value).is_none());
    }
}
