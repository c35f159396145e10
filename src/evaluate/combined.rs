//! The combinations of one candidate's Q-estimators (docs/method.md §9, §9.1, §10): SSW
//! and PSSW over every Q-estimator that ran, SSWPR along the first one's partial rollouts
//! that has them, its rollout states valued by the first other one with Q-networks, and
//! AVG, the mean of their medians. With fewer than two Q-estimators there is nothing to
//! combine.

use super::EvaluateConfig;
use super::actions::EvaluatedActions;
use super::q_family::QOutputs;
use crate::env::{Task, UserTask};
use crate::estimate::combination::{CombinationRequest, NamedSets, PartialRollouts, combination};
use crate::estimate::sets::MethodSets;
use crate::predictions::Predictions;
use crate::{Result, Scalar};

/// The combinations per query, with the weights the intervals' refits keep.
pub(super) struct Combined {
    /// SSW per query.
    pub(super) ssw: Vec<Scalar>,
    /// SSWPR per query.
    pub(super) sswpr: Vec<Scalar>,
    /// Each refit's SSWPR per query (docs/method.md §18).
    pub(super) sswpr_refits: Predictions,
    /// PSSW per query.
    pub(super) pssw: Vec<Scalar>,
    /// Per Q-estimator (in the outputs' order), SSW's weight on its median per query.
    pub(super) weights: Vec<Vec<Scalar>>,
    /// Per Q-estimator, PSSW's weight on its median per query.
    pub(super) pssw_weights: Vec<Vec<Scalar>>,
}

/// The combinations of `outputs` (`None` with fewer than two, or without a model's
/// partial rollouts and Q-networks to value them by).
///
/// # Errors
/// If a prediction at the rollout states fails, or as [`combination`].
pub(super) fn combine<C: EvaluatedActions>(
    outputs: &[QOutputs<C>],
    task: &UserTask,
    config: &EvaluateConfig,
) -> Result<Option<Combined>> {
    let Some(model) = outputs.iter().position(|o| o.rollouts.is_some()) else {
        return Ok(None);
    };
    let q = outputs.iter().enumerate().find_map(|(i, o)| {
        let networks = o.networks.as_ref().filter(|_| i != model)?;
        Some((i, networks))
    });
    let (Some((q, networks)), Some(r)) = (q, outputs[model].rollouts.as_ref()) else {
        return Ok(None);
    };
    // The model values a rollout state by the rest of its rollout, `t` steps in: a
    // Q-network that reads the step reads it there too (docs/method.md §14.24).
    let steps: Vec<usize> = r
        .paths
        .iter()
        .flatten()
        .flat_map(|p| 1..=p.states.len())
        .collect();
    let space = task.action_space();
    let at_rollouts = networks.predict_in_at(r.index.queries(), space, Some(&steps))?;
    let none = Predictions::zeros(config.members, 0);
    let methods: Vec<NamedSets<'_>> = outputs
        .iter()
        .enumerate()
        .map(|(i, o)| NamedSets {
            name: o.method.key(),
            sets: MethodSets {
                tuples: &o.tuples,
                reference: &o.reference,
                values: &none,
                rollout: match i {
                    _ if i == model => &r.values,
                    _ if i == q => &at_rollouts,
                    _ => &none,
                },
            },
        })
        .collect();
    let comb = combination(&CombinationRequest {
        methods: &methods,
        rollouts: PartialRollouts {
            model,
            q_function: q,
            paths: &r.paths,
            index: &r.index,
            ks: &[config.k],
        },
        c: config.c,
        gamma: task.spec().gamma,
    })?;
    Ok(Some(Combined {
        ssw: comb.ssw,
        sswpr: comb.sswpr.into_iter().next().unwrap_or_default(),
        sswpr_refits: comb
            .sswpr_refits
            .into_iter()
            .next()
            .unwrap_or_else(|| Predictions::zeros(config.members, 0)),
        pssw: comb.pssw,
        weights: comb.weights,
        pssw_weights: comb.pssw_weights,
    }))
}

/// AVG per query: the mean of the estimators' `medians` (none with fewer than two).
pub(super) fn average(medians: &[Vec<Scalar>]) -> Option<Vec<Scalar>> {
    let n = medians.len();
    let first = medians.first().filter(|_| n >= 2)?;
    Some(
        (0..first.len())
            .map(|i| medians.iter().map(|m| m[i]).sum::<Scalar>() / n as Scalar)
            .collect(),
    )
}

#[cfg(test)]
mod tests {
    use super::average;

    #[test]
    fn avg_is_the_mean_of_two_or_more_medians_bit_for_bit_the_pairs_half_sum() {
        let (a, b, c) = (
            vec![1.0, -3.25, 0.1],
            vec![2.0, 7.5, 0.2],
            vec![6.0, 1.0, 0.3],
        );
        let two = average(&[a.clone(), b.clone()]).unwrap();
        let want: Vec<f64> = a.iter().zip(&b).map(|(x, y)| 0.5 * (x + y)).collect();
        assert_eq!(two, want);
        let three = average(&[a.clone(), b, c]).unwrap();
        assert_eq!(three[0], 3.0);
        assert!((three[2] - 0.2).abs() < 1e-15);
        assert!(average(&[a]).is_none() && average(&[]).is_none());
    }
}
