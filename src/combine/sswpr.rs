//! SSW via partial rollouts (docs/method.md §10), as a function of the rollouts' outputs.
//!
//! For one query `(s, a)`: each learned dynamics model `i` is rolled out from `(s, a)`
//! under the evaluation policy for up to `k_max` steps. At step `t` the rollout has
//! collected `CR_t^i = sum_{u < t} gamma^u r_hat(s_u, a_u)` and stands at `(s_t, a_t)`,
//! where every FQE/model pair `j` predicts `SSW_j = (1 - alpha) Q_FQE,j + alpha Q_MB,j`
//! (`alpha` from the full ensembles there). The step-`t` values are
//! `v_t^{i,j} = CR_t^i + gamma^t SSW_j`, or `CR_tau^i` once rollout `i` ended at step
//! `tau <= t`. The estimate is `sum_t w_t median_t` over `t = 1..k` with
//! `w = softmax(-std_t)`, medians and sample standard deviations taken over all `(i, j)`.
//!
//! One set of rollouts of length `k_max` serves every horizon `k <= k_max`: the step-`t`
//! values do not depend on `k`.

use super::stats::{median_sorted, sort, std_sorted};
use crate::{Error, Result, Scalar};

/// The outputs of one partial rollout of one dynamics model from a query.
#[derive(Clone, Debug, PartialEq)]
pub struct PartialRollout {
    /// `CR_t` for `t = 1..=k_max`: discounted predicted reward collected before step `t`.
    pub discounted_rewards: Vec<Scalar>,
    /// The step `tau` (1-based) at which the rollout reached a terminal state, if it did.
    /// Entries of the other fields at steps after `tau` are not read.
    pub ended_at: Option<usize>,
    /// `alpha` at the rollout state of each step `t = 1..=k_max` (docs/method.md §9, from
    /// the full ensembles).
    pub alpha: Vec<Scalar>,
    /// `Q_FQE,j(s_t, a_t)`, step-major: step `t` (1-based) holds pairs `j` at
    /// `(t - 1) * pairs .. t * pairs`.
    pub fqe: Vec<Scalar>,
    /// `Q_MB,j(s_t, a_t)`, laid out like `fqe`.
    pub mb: Vec<Scalar>,
}

impl PartialRollout {
    /// Number of steps recorded.
    pub fn steps(&self) -> usize {
        self.discounted_rewards.len()
    }
}

/// The SSWPR estimate of one query with its per-step details.
#[derive(Clone, Debug, PartialEq)]
pub struct SswprEstimate {
    /// `sum_t w_t median_t`.
    pub estimate: Scalar,
    /// `median_t` over all (rollout, pair) values, `t = 1..=k`.
    pub medians: Vec<Scalar>,
    /// Sample standard deviation of the same values.
    pub stds: Vec<Scalar>,
    /// `softmax(-std)` over `t`: non-negative, summing to 1.
    pub weights: Vec<Scalar>,
}

/// SSWPR with horizon `k` for one query from its rollouts (one per dynamics model), each
/// with `pairs` FQE/model predictions per step.
///
/// # Errors
/// no rollouts, `k` of 0 or beyond a rollout's length, fewer than two values per
/// step (a spread needs two), inconsistent lengths, `alpha` outside `[0, 1]`, `gamma`
/// outside `(0, 1]`, or a non-finite value that the estimate would read (the error names
/// the rollout, the step and the pair).
pub fn sswpr(
    rollouts: &[PartialRollout],
    pairs: usize,
    gamma: Scalar,
    k: usize,
) -> Result<SswprEstimate> {
    validate(rollouts, pairs, gamma, k)?;
    let n = rollouts.len() * pairs;
    let mut values = Vec::with_capacity(n);
    let mut medians = Vec::with_capacity(k);
    let mut stds = Vec::with_capacity(k);
    let mut discount = 1.0;
    for t in 1..=k {
        discount *= gamma;
        values.clear();
        for r in rollouts {
            match r.ended_at {
                Some(tau) if tau <= t => {
                    let cr = r.discounted_rewards[tau - 1];
                    values.extend(std::iter::repeat_n(cr, pairs));
                }
                _ => {
                    let cr = r.discounted_rewards[t - 1];
                    let alpha = r.alpha[t - 1];
                    let at = (t - 1) * pairs;
                    for j in 0..pairs {
                        let ssw = (1.0 - alpha) * r.fqe[at + j] + alpha * r.mb[at + j];
                        values.push(cr + discount * ssw);
                    }
                }
            }
        }
        sort(&mut values);
        medians.push(median_sorted(&values));
        stds.push(std_sorted(&values));
    }
    let weights = softmax_neg(&stds);
    let (lo, hi) = medians
        .iter()
        .fold((Scalar::INFINITY, Scalar::NEG_INFINITY), |(l, h), &m| {
            (l.min(m), h.max(m))
        });
    let estimate: Scalar = weights.iter().zip(&medians).map(|(w, m)| w * m).sum();
    Ok(SswprEstimate {
        // The weights sum to 1, so the clamp only removes rounding.
        estimate: estimate.clamp(lo, hi),
        medians,
        stds,
        weights,
    })
}

/// One refit's SSWPR of a query (docs/method.md §18): rollout `b` with FQE/model pair
/// `b` alone in place of the medians over every (rollout, pair), `sum_t w_t v_t^{b,b}`
/// with the full estimate's step weights `weights` (its horizon is their count). Inputs
/// as [`sswpr`] validated them.
///
/// # Panics
/// If `b` is not a rollout and a pair, or `weights` is longer than a rollout.
#[track_caller]
pub fn sswpr_refit(
    rollouts: &[PartialRollout],
    pairs: usize,
    gamma: Scalar,
    weights: &[Scalar],
    b: usize,
) -> Scalar {
    assert!(
        b < rollouts.len() && b < pairs,
        "refit {b} of {pairs} pairs"
    );
    let r = &rollouts[b];
    let mut discount = 1.0;
    let mut total = 0.0;
    for (t, w) in (1..=weights.len()).zip(weights) {
        discount *= gamma;
        let v = match r.ended_at {
            Some(tau) if tau <= t => r.discounted_rewards[tau - 1],
            _ => {
                let alpha = r.alpha[t - 1];
                let at = (t - 1) * pairs + b;
                let ssw = (1.0 - alpha) * r.fqe[at] + alpha * r.mb[at];
                r.discounted_rewards[t - 1] + discount * ssw
            }
        };
        total += w * v;
    }
    total
}

/// `softmax(-x)`, shifted by `min x` so no term overflows.
fn softmax_neg(x: &[Scalar]) -> Vec<Scalar> {
    let min = x.iter().copied().fold(Scalar::INFINITY, Scalar::min);
    let e: Vec<Scalar> = x.iter().map(|v| (-(v - min)).exp()).collect();
    let total: Scalar = e.iter().sum();
    e.into_iter().map(|v| v / total).collect()
}

fn validate(rollouts: &[PartialRollout], pairs: usize, gamma: Scalar, k: usize) -> Result<()> {
    if rollouts.is_empty() {
        return Err(Error::input("sswpr", "no rollouts given"));
    }
    if !(gamma > 0.0 && gamma <= 1.0) {
        return Err(Error::config(
            "gamma",
            format!("must lie in (0, 1], got {gamma}"),
        ));
    }
    if k == 0 {
        return Err(Error::config("k", "the horizon must be at least 1"));
    }
    if rollouts.len() * pairs < 2 {
        return Err(Error::input(
            "sswpr",
            format!(
                "{} rollout(s) x {pairs} pair(s): a standard deviation needs at least 2 values",
                rollouts.len()
            ),
        ));
    }
    for (i, r) in rollouts.iter().enumerate() {
        validate_rollout(i, r, pairs, k)?;
    }
    Ok(())
}

/// Rollout `i`'s lengths and end, and every value the estimate reads at horizon `k`.
fn validate_rollout(i: usize, r: &PartialRollout, pairs: usize, k: usize) -> Result<()> {
    let at = |what: &str| format!("rollout {i}, {what}");
    let steps = r.steps();
    if k > steps {
        return Err(Error::input(
            at("length"),
            format!("has {steps} steps, horizon k = {k}"),
        ));
    }
    if r.alpha.len() != steps || r.fqe.len() != steps * pairs || r.mb.len() != steps * pairs {
        return Err(Error::input(
            at("length"),
            format!(
                "{steps} rewards need {steps} alphas and {} predictions per method; got {}, \
                 {} and {}",
                steps * pairs,
                r.alpha.len(),
                r.fqe.len(),
                r.mb.len()
            ),
        ));
    }
    if let Some(tau) = r.ended_at
        && (tau == 0 || tau > steps)
    {
        return Err(Error::input(
            at("ended_at"),
            format!("{tau} is not a step in 1..={steps}"),
        ));
    }
    let last_read = r.ended_at.map_or(k, |tau| tau.min(k));
    for t in 1..=last_read {
        let cr = r.discounted_rewards[t - 1];
        if !cr.is_finite() {
            return Err(Error::input(
                at(&format!("step {t}")),
                format!("reward sum {cr} is not finite"),
            ));
        }
        if r.ended_at.is_some_and(|tau| tau <= t) {
            continue;
        }
        let alpha = r.alpha[t - 1];
        if !(0.0..=1.0).contains(&alpha) {
            return Err(Error::input(
                at(&format!("step {t}")),
                format!("alpha {alpha} is outside [0, 1]"),
            ));
        }
        for j in 0..pairs {
            for (name, v) in [
                ("fqe", r.fqe[(t - 1) * pairs + j]),
                ("mb", r.mb[(t - 1) * pairs + j]),
            ] {
                if !v.is_finite() {
                    return Err(Error::input(
                        at(&format!("step {t}, pair {j}")),
                        format!("{name} prediction {v} is not finite"),
                    ));
                }
            }
        }
    }
    Ok(())
}
