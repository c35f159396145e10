//! The warnings read off the estimators' values rather than the inputs (docs/evaluate.md,
//! "Warnings"): FQE against MB, a disagreement beyond what their members explain, with
//! the side the members' spreads favour; and an FQE whose members stopped before their
//! target networks could carry rewards over the candidate's horizon.

use super::checks::{Warning, WarningKind, beyond_share};
use super::selection::DIRECT_METHODS;
use super::{Estimates, EvaluateConfig, TerminationReport};
use crate::Scalar;
use crate::env::{Task, UserTask};
use crate::estimate::Method;
use crate::ope::StopReason;
use crate::predictions::Predictions;

/// The gap must also exceed this many times the root sum of squares of the two
/// ensembles' member-value standard deviations (what resampling alone explains).
pub const DISAGREE_NOISE: Scalar = 2.0;
/// A side is favoured when its members' mean spread at the initial states is below this
/// share of the other side's.
pub const FAVOUR_RATIO: Scalar = 0.5;
/// Rewards reach the value over at most this many steps: gamma^H >= 0.01.
pub const DISCOUNT_MASS: Scalar = 0.01;

/// One ensemble's value as the checks read it.
#[derive(Clone, Copy, Debug)]
pub struct SideValue {
    /// The ensemble's value (its members' median, weighed over the initial states).
    pub value: Scalar,
    /// The standard deviation of its members' values.
    pub member_sd: Scalar,
    /// Its members' mean spread at the initial-state queries.
    pub spread: Scalar,
}

/// Each member's value: its predictions on the first `weights.len()` queries, weighed,
/// over `episodes` initial states.
pub fn member_values(p: &Predictions, weights: &[Scalar], episodes: usize) -> Vec<Scalar> {
    (0..p.members())
        .map(|b| {
            let total: Scalar = weights
                .iter()
                .enumerate()
                .map(|(q, w)| w * p.get(b, q))
                .sum();
            total / episodes.max(1) as Scalar
        })
        .collect()
}

/// The population standard deviation of `v` (0 for fewer than two values).
pub fn sd(v: &[Scalar]) -> Scalar {
    if v.len() < 2 {
        return 0.0;
    }
    let mean = v.iter().sum::<Scalar>() / v.len() as Scalar;
    (v.iter().map(|x| (x - mean).powi(2)).sum::<Scalar>() / v.len() as Scalar).sqrt()
}

/// Why a side's small spread is no evidence: FQE's members all stopped before they
/// propagated (they agree on a shrunk value), or a warning about the model rollouts'
/// ending fired (rollouts that cannot end, or end wrongly, agree by construction).
#[derive(Clone, Copy, Debug, Default)]
pub struct Suspect {
    /// FQE's members stopped short ([`under_propagated`]).
    pub fqe: bool,
    /// A warning about the rollouts' ending fired.
    pub mb: bool,
}

/// FQE and MB disagreeing by more than
/// [`DISAGREE_SHARE`](super::checks::DISAGREE_SHARE) of the larger value and by
/// more than [`DISAGREE_NOISE`] times what their members' values spread. It concerns
/// every method but the favoured side: MB when its mean spread at the initial states is
/// below [`FAVOUR_RATIO`] of FQE's, FQE the other way round, neither otherwise or when
/// the side that would be favoured is `suspect`.
pub fn disagreement(fqe: SideValue, mb: SideValue, suspect: Suspect) -> Option<Warning> {
    let gap = (fqe.value - mb.value).abs();
    let scale = fqe.value.abs().max(mb.value.abs());
    let noise = fqe.member_sd.hypot(mb.member_sd);
    if !(beyond_share(fqe.value, mb.value) && gap > DISAGREE_NOISE * noise) {
        return None;
    }
    let favoured = if mb.spread < FAVOUR_RATIO * fqe.spread && !suspect.mb {
        Some(Method::Mb)
    } else if fqe.spread < FAVOUR_RATIO * mb.spread && !suspect.fqe {
        Some(Method::Fqe)
    } else {
        None
    };
    let methods: Vec<Method> = DIRECT_METHODS
        .into_iter()
        .filter(|&m| Some(m) != favoured)
        .collect();
    let evidence = match favoured {
        Some(m) => format!(
            "the evidence favours {m}: its members spread {:.4} at the initial states \
             against {:.4} for {}",
            if m == Method::Mb {
                mb.spread
            } else {
                fqe.spread
            },
            if m == Method::Mb {
                fqe.spread
            } else {
                mb.spread
            },
            if m == Method::Mb {
                Method::Fqe
            } else {
                Method::Mb
            },
        ),
        None => format!(
            "neither side is favoured: their members spread {:.4} (FQE) and {:.4} (MB) at \
             the initial states{}",
            fqe.spread,
            mb.spread,
            match (suspect.fqe, suspect.mb) {
                (true, true) =>
                    ", FQE's members stopped before they propagated and the \
                                 rollouts' ending is in doubt",
                (true, false) => ", and FQE's members stopped before they propagated",
                (false, true) => ", and the rollouts' ending is in doubt (above)",
                (false, false) => "",
            }
        ),
    };
    Some(Warning {
        kind: WarningKind::MethodsDisagree,
        methods,
        message: format!(
            "FQE ({:.4}) and MB ({:.4}) differ by {gap:.4}, {:.0}% of the larger value and \
             {:.1} times what their members' values spread ({noise:.4}): at least one is \
             more than 10% off, and a combination of them is as uncertain; {evidence}",
            fqe.value,
            mb.value,
            100.0 * gap / scale.max(Scalar::MIN_POSITIVE),
            gap / noise.max(Scalar::MIN_POSITIVE),
        ),
        remedy: "read the favoured side's value, check the other side's warnings, and \
                 compare --members 10 and another --seed; more data where the policy acts \
                 narrows both"
            .into(),
    })
}

/// The steps over which rewards reach a value discounted by `gamma`, capped by the
/// `horizon` the candidate's rollouts show (its task's horizon without rollouts).
pub fn effective_horizon(gamma: Scalar, horizon: Scalar) -> Scalar {
    let mass = if gamma > 0.0 && gamma < 1.0 {
        (DISCOUNT_MASS.ln() / gamma.ln()).ceil()
    } else {
        Scalar::INFINITY
    };
    mass.min(horizon)
}

/// FQE's members stopped, at the median, after fewer target syncs than the
/// [`effective_horizon`] (`stopped_at`: each member's stopping step): each sync carries
/// a reward one step further back, so its Q has not seen the rewards beyond.
pub fn under_propagated(
    stopped_at: &[usize],
    target_every: usize,
    horizon: Scalar,
) -> Option<Warning> {
    if stopped_at.is_empty() || target_every == 0 {
        return None;
    }
    let mut syncs: Vec<usize> = stopped_at.iter().map(|s| s / target_every).collect();
    syncs.sort_unstable();
    let median = syncs[syncs.len() / 2] as Scalar;
    if median >= horizon {
        return None;
    }
    Some(Warning {
        kind: WarningKind::FqeUnderPropagated,
        methods: WarningKind::FqeUnderPropagated.methods(),
        message: format!(
            "FQE's members stopped after {median:.0} target syncs at the median (every \
             {target_every} steps), fewer than the {horizon:.0} steps over which this \
             policy's rewards reach its value: its Q has not carried the later rewards \
             back, and its value is shrunk toward the first steps' rewards"
        ),
        remedy: format!(
            "give FQE at least {} steps (--fqe-steps; with --fqe-floor horizon, the \
             default, no member then stops before them)",
            horizon.ceil() as usize * target_every
        ),
    })
}

/// What [`value_warnings`] reads of an evaluation.
pub struct ValueChecks<'a> {
    /// FQE's value, its members' values and their mean spread at the initial states,
    /// when it has a value.
    pub fqe: Option<(Scalar, Vec<Scalar>, Scalar)>,
    /// The same for MB, when it ran.
    pub mb: Option<(Scalar, Vec<Scalar>, Scalar)>,
    /// Each FQE member's stopping step.
    pub stopped_at: &'a [usize],
    /// FQE's steps between target syncs.
    pub target_every: usize,
    /// The task's discount.
    pub gamma: Scalar,
    /// The policy's horizon: its rollouts' mean length where they ran, the task's
    /// otherwise.
    pub horizon: Scalar,
    /// Whether a warning about the rollouts' ending fired.
    pub rollouts_in_doubt: bool,
}

/// The warnings of this module from what they read.
pub fn checks(c: &ValueChecks<'_>) -> Vec<Warning> {
    let side = |(value, members, spread): &(Scalar, Vec<Scalar>, Scalar)| SideValue {
        value: *value,
        member_sd: sd(members),
        spread: *spread,
    };
    let horizon = effective_horizon(c.gamma, c.horizon);
    let short = under_propagated(c.stopped_at, c.target_every, horizon);
    let mut out = Vec::new();
    if let (Some(fqe), Some(mb)) = (&c.fqe, &c.mb) {
        let suspect = Suspect {
            fqe: short.is_some(),
            mb: c.rollouts_in_doubt,
        };
        out.extend(disagreement(side(fqe), side(mb), suspect));
    }
    out.extend(short);
    out
}

/// The warnings of this module for one evaluation, in a fixed order: the disagreement,
/// then propagation; `earlier` are the evaluation's other warnings (a rollout warning
/// among them keeps MB from being favoured).
pub(super) fn value_warnings(
    (task, config): (&UserTask, &EvaluateConfig),
    (value, spread): (&Estimates, (Scalar, Option<Scalar>)),
    (q_fqe, q_mb): (&Predictions, Option<&Predictions>),
    (weights, episodes): (&[Scalar], usize),
    (stops, termination): (&[(StopReason, usize)], &TerminationReport),
    earlier: &[Warning],
) -> Vec<Warning> {
    let rollouts_in_doubt = earlier.iter().any(|w| {
        matches!(
            w.kind,
            WarningKind::RolloutsCannotEnd
                | WarningKind::DegenerateSpread
                | WarningKind::RolloutLength
                | WarningKind::PoorTerminationModel
                | WarningKind::UnreachableTermination
        )
    });
    let side = |v: Option<Scalar>, p: &Predictions, s: Scalar| {
        v.map(|v| (v, member_values(p, weights, episodes), s))
    };
    checks(&ValueChecks {
        fqe: side(value[Method::Fqe], q_fqe, spread.0),
        mb: q_mb
            .zip(spread.1)
            .and_then(|(m, s)| side(value[Method::Mb], m, s)),
        stopped_at: &stops.iter().map(|s| s.1).collect::<Vec<_>>(),
        target_every: config.fqe.target_every,
        gamma: task.spec().gamma,
        horizon: policy_horizon(task, termination),
        rollouts_in_doubt,
    })
}

/// The policy's horizon as its rollouts show it (their mean length over the members),
/// the task's without rollouts.
fn policy_horizon(task: &UserTask, termination: &TerminationReport) -> Scalar {
    let steps = &termination.rollout_mean_steps;
    if steps.is_empty() {
        return task.horizon() as Scalar;
    }
    steps.iter().sum::<Scalar>() / steps.len() as Scalar
}

#[cfg(test)]
mod tests {
    use super::*;

    fn side(value: Scalar, member_sd: Scalar, spread: Scalar) -> SideValue {
        SideValue {
            value,
            member_sd,
            spread,
        }
    }

    #[test]
    fn a_gap_fires_only_beyond_both_its_share_and_the_members_noise() {
        // 15% apart: within what two estimates within 10% can differ by.
        assert!(
            disagreement(
                side(100.0, 1.0, 1.0),
                side(85.0, 1.0, 1.0),
                Suspect::default()
            )
            .is_none()
        );
        // 30% apart but the members spread as much: noise.
        assert!(
            disagreement(
                side(100.0, 12.0, 1.0),
                side(70.0, 12.0, 1.0),
                Suspect::default()
            )
            .is_none()
        );
        // 30% apart, beyond noise, MB's members spread a tenth of FQE's: MB favoured.
        let w = disagreement(
            side(-100.0, 2.0, 10.0),
            side(-70.0, 2.0, 1.0),
            Suspect::default(),
        )
        .unwrap();
        assert_eq!(w.kind, WarningKind::MethodsDisagree);
        assert!(!w.methods.contains(&Method::Mb) && w.methods.contains(&Method::Fqe));
        assert!(w.message.contains("favours MB"), "{}", w.message);
        // Comparable spreads: every method.
        let w = disagreement(
            side(100.0, 2.0, 1.0),
            side(70.0, 2.0, 1.5),
            Suspect::default(),
        )
        .unwrap();
        assert_eq!(w.methods, DIRECT_METHODS.to_vec());
        // FQE's members spread a tenth of MB's: FQE favoured, unless they stopped short.
        let w = disagreement(
            side(100.0, 2.0, 0.1),
            side(70.0, 2.0, 1.0),
            Suspect::default(),
        )
        .unwrap();
        assert!(!w.methods.contains(&Method::Fqe), "{w:?}");
        let fqe_short = Suspect {
            fqe: true,
            mb: false,
        };
        let w = disagreement(side(100.0, 2.0, 0.1), side(70.0, 2.0, 1.0), fqe_short).unwrap();
        assert_eq!(w.methods, DIRECT_METHODS.to_vec());
        assert!(w.message.contains("stopped before"), "{}", w.message);
        // MB's members agree exactly (rollouts that cannot end): not favoured either.
        let in_doubt = Suspect {
            fqe: false,
            mb: true,
        };
        let w = disagreement(side(33.0, 1.0, 2.0), side(99.0, 0.0, 0.0), in_doubt).unwrap();
        assert_eq!(w.methods, DIRECT_METHODS.to_vec());
    }

    #[test]
    fn propagation_is_judged_against_the_discounted_horizon() {
        assert_eq!(effective_horizon(0.99, 1000.0), 459.0);
        assert_eq!(effective_horizon(0.99, 50.0), 50.0);
        // Median 45 syncs against 50 steps fires; 50 does not.
        let w = under_propagated(&[4500, 4500, 9000], 100, 50.0).unwrap();
        assert!(w.message.contains("45 target syncs"), "{}", w.message);
        assert!(!w.methods.contains(&Method::Mb));
        assert!(under_propagated(&[5000, 5000, 100], 100, 50.0).is_none());
    }

    #[test]
    fn member_values_weigh_the_first_queries() {
        // Two members, three queries (the third not an initial state), weights 1 and 1
        // over two episodes.
        let p = Predictions::from_member_rows(&[[1.0, 3.0, 100.0], [2.0, 4.0, -100.0]]).unwrap();
        assert_eq!(member_values(&p, &[1.0, 1.0], 2), vec![2.0, 3.0]);
        assert_eq!(sd(&[2.0, 4.0]), 1.0);
    }
}
