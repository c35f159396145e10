//! SSWPR's assembly (docs/method.md §10): from each query's partial rollouts (one per
//! dynamics model) and both methods' member predictions at the rollout states to
//! [`crate::combine::PartialRollout`]s and SSWPR estimates for any horizons.
//!
//! The rollout states of a whole query set are flattened (each rollout's recorded states
//! at `offset .. offset + recorded`), so `alpha` and every member's predictions are
//! computed once for all of them.

use crate::combine::{PartialRollout, sswpr, sswpr_refit};
use crate::predictions::Predictions;
use crate::{Error, Result, Scalar};

/// One partial rollout of a query, as SSWPR reads it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RolloutSpan<'a> {
    /// `CR_t` for `t = 1..=k_max`.
    pub discounted_rewards: &'a [Scalar],
    /// The step at which the rollout ended, if it did within `k_max`.
    pub ended_at: Option<usize>,
    /// Where its recorded states start among the flattened rollout states.
    pub offset: usize,
    /// How many states it recorded (fewer than `k_max` when it ended).
    pub recorded: usize,
}

/// Everything SSWPR needs for a query set.
#[derive(Clone, Copy, Debug)]
pub struct SswprRequest<'a> {
    /// Per query, its rollouts (one per dynamics model).
    pub spans: &'a [Vec<RolloutSpan<'a>>],
    /// The first method's members (FQE) at every flattened rollout state.
    pub first: &'a Predictions,
    /// The second method's members (model-based) there, member `j` paired with the
    /// first method's member `j`.
    pub second: &'a Predictions,
    /// SSW's weight on the second method at every flattened rollout state.
    pub alpha: &'a [Scalar],
    /// Discount.
    pub gamma: Scalar,
}

/// SSWPR of a query set, per requested horizon.
#[derive(Clone, Debug, PartialEq)]
pub struct SswprSet {
    /// Per horizon, the estimate of every query.
    pub estimates: Vec<Vec<Scalar>>,
    /// Per horizon, the step weights `w_t` averaged over the queries.
    pub mean_weights: Vec<Vec<Scalar>>,
    /// Per horizon, each refit's estimate of every query (`members x queries`, refit `b`
    /// from rollout and pair `b` alone: [`crate::combine::sswpr_refit`]).
    pub refits: Vec<Predictions>,
}

impl SswprRequest<'_> {
    /// The partial rollouts of query `q`, each holding every recorded step.
    ///
    /// # Errors
    /// If a recorded step's predictions do not fit the members, or SSWPR's inputs are
    /// invalid (see [`crate::combine::sswpr()`]).
    pub fn rollouts(&self, q: usize) -> Result<Vec<PartialRollout>> {
        let pairs = self.first.members();
        self.spans[q]
            .iter()
            .enumerate()
            .map(|(i, span)| {
                let steps = span.discounted_rewards.len();
                let recorded = span.recorded.min(steps);
                if span.offset + recorded > self.alpha.len() {
                    return Err(Error::input(
                        format!("query {q}, rollout {i}"),
                        format!(
                            "its {recorded} recorded states start at {} of {} rollout states",
                            span.offset,
                            self.alpha.len()
                        ),
                    ));
                }
                let mut r = PartialRollout {
                    discounted_rewards: span.discounted_rewards.to_vec(),
                    ended_at: span.ended_at,
                    alpha: vec![0.0; steps],
                    fqe: vec![0.0; steps * pairs],
                    mb: vec![0.0; steps * pairs],
                };
                for t in 0..recorded {
                    let at = span.offset + t;
                    r.alpha[t] = self.alpha[at];
                    for j in 0..pairs {
                        r.fqe[t * pairs + j] = self.first.get(j, at);
                        r.mb[t * pairs + j] = self.second.get(j, at);
                    }
                }
                Ok(r)
            })
            .collect()
    }
}

/// SSWPR of every query of `request` for each horizon in `ks` (each at most the recorded
/// rollout length).
///
/// # Errors
/// If the two methods' member counts differ, a horizon exceeds the recorded rollouts,
/// or a rollout is invalid (see [`crate::combine::sswpr()`]).
pub fn sswpr_set(request: &SswprRequest<'_>, ks: &[usize]) -> Result<SswprSet> {
    let pairs = request.first.members();
    if request.second.members() != pairs {
        return Err(Error::shape(
            "SSWPR pairs (members of the second method)",
            pairs,
            request.second.members(),
        ));
    }
    let n = request.spans.len();
    let mut estimates = vec![Vec::with_capacity(n); ks.len()];
    let mut weight_sums: Vec<Vec<Scalar>> = ks.iter().map(|&k| vec![0.0; k]).collect();
    let mut refits: Vec<Predictions> = ks.iter().map(|_| Predictions::zeros(pairs, n)).collect();
    for q in 0..n {
        let rollouts = request.rollouts(q)?;
        for (h, &k) in ks.iter().enumerate() {
            let e = sswpr(&rollouts, pairs, request.gamma, k)
                .map_err(|e| Error::input(format!("SSWPR, query {q}"), e.to_string()))?;
            estimates[h].push(e.estimate);
            for b in 0..pairs.min(rollouts.len()) {
                let v = sswpr_refit(&rollouts, pairs, request.gamma, &e.weights, b);
                refits[h].set(b, q, v);
            }
            for (s, w) in weight_sums[h].iter_mut().zip(&e.weights) {
                *s += w;
            }
        }
    }
    for w in weight_sums.iter_mut().flatten() {
        *w /= n.max(1) as Scalar;
    }
    Ok(SswprSet {
        estimates,
        mean_weights: weight_sums,
        refits,
    })
}
