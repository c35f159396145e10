//! One pair's combination of member predictions: SSW (SPEC 9) on the tuples and the
//! policy-value queries, and SSWPR (SPEC 10) from the model-based members' partial
//! rollouts, for any quantile level `c` and horizons `k` (the ablations re-run this
//! on the same predictions).

use faer::Mat;

use crate::combine::{
    Combined, Ensemble, MethodPredictions, PartialRollout, SswConfig, combine, sswpr,
};
use crate::ope::ModelPath;
use crate::{Error, Result, Scalar};

/// One method's member predictions (`members x queries`) on every query set of a pair.
#[derive(Clone, Debug)]
pub struct MethodMatrices {
    /// On the evaluation tuples.
    pub tuples: Mat<Scalar>,
    /// On SSW's reference set.
    pub reference: Mat<Scalar>,
    /// On the policy-value queries.
    pub values: Mat<Scalar>,
    /// On the partial-rollout states, in [`RolloutIndex`] order.
    pub rollout: Mat<Scalar>,
}

/// The partial-rollout states of a pair, flattened: member `i`'s rollout from tuple `q`
/// contributes its recorded states `s_1, s_2, ...` starting at `offsets[i][q]`.
#[derive(Clone, Debug, PartialEq)]
pub struct RolloutIndex {
    /// Start of each (member, tuple) rollout's states.
    pub offsets: Vec<Vec<usize>>,
    /// The states.
    pub states: Vec<Vec<Scalar>>,
    /// The evaluation policy's action at each.
    pub actions: Vec<usize>,
    /// The member whose rollout produced each.
    pub member: Vec<usize>,
}

impl RolloutIndex {
    /// Flattens `paths` (`members x tuples`).
    pub fn new(paths: &[Vec<ModelPath>]) -> Self {
        let mut index = RolloutIndex {
            offsets: Vec::with_capacity(paths.len()),
            states: Vec::new(),
            actions: Vec::new(),
            member: Vec::new(),
        };
        for (i, member_paths) in paths.iter().enumerate() {
            let mut offsets = Vec::with_capacity(member_paths.len());
            for p in member_paths {
                offsets.push(index.states.len());
                index.states.extend(p.states.iter().cloned());
                index.actions.extend(&p.actions);
                index.member.extend(std::iter::repeat_n(i, p.states.len()));
            }
            index.offsets.push(offsets);
        }
        index
    }

    /// Number of rollout states.
    pub fn len(&self) -> usize {
        self.states.len()
    }

    /// Whether there are none (every rollout ended at its first step).
    pub fn is_empty(&self) -> bool {
        self.states.is_empty()
    }
}

/// Everything one combination produces for a pair.
#[derive(Clone, Debug, PartialEq)]
pub struct Combination {
    /// SSW per tuple.
    pub ssw: Vec<Scalar>,
    /// FQE's instability per tuple.
    pub u_fqe: Vec<Scalar>,
    /// The model-based method's instability per tuple.
    pub u_mb: Vec<Scalar>,
    /// SSW's weight on the model-based median per tuple (`alpha`).
    pub alpha: Vec<Scalar>,
    /// SSW per policy-value query.
    pub value_ssw: Vec<Scalar>,
    /// SSWPR per tuple, one vector per requested horizon.
    pub sswpr: Vec<Vec<Scalar>>,
    /// SSWPR's step weights averaged over the tuples, per requested horizon.
    pub sswpr_weights: Vec<Vec<Scalar>>,
}

/// SSW of the FQE and model-based member predictions (`members x queries`) on queries,
/// with quantiles from the same methods' predictions on the reference set.
pub fn ssw_of(
    ref_fqe: &Mat<Scalar>,
    q_fqe: &Mat<Scalar>,
    ref_mb: &Mat<Scalar>,
    q_mb: &Mat<Scalar>,
    c: Scalar,
) -> Result<Combined> {
    let methods = [("fqe", ref_fqe, q_fqe), ("mb", ref_mb, q_mb)]
        .iter()
        .map(|(m, r, q)| {
            Ok(MethodPredictions {
                name: m.to_string(),
                reference: Ensemble::from_members_by_tuples(&format!("{m} reference"), r.as_ref())?,
                query: Ensemble::from_members_by_tuples(&format!("{m} query"), q.as_ref())?,
            })
        })
        .collect::<Result<Vec<_>>>()?;
    combine(&methods, &SswConfig { c })
}

/// SSW and SSWPR of one pair at quantile level `c`, SSWPR for each horizon in `ks`
/// (each at most the recorded rollout length). FQE member `j` pairs with model `j`.
pub fn combination(
    fqe: &MethodMatrices,
    mb: &MethodMatrices,
    paths: &[Vec<ModelPath>],
    index: &RolloutIndex,
    c: Scalar,
    ks: &[usize],
    gamma: Scalar,
) -> Result<Combination> {
    let members = fqe.tuples.nrows();
    if mb.tuples.nrows() != members || paths.len() != members {
        return Err(Error::shape(
            "SSWPR members (FQE, model-based, rollouts)",
            members,
            mb.tuples.nrows().min(paths.len()),
        ));
    }
    let on_tuples = ssw_of(&fqe.reference, &fqe.tuples, &mb.reference, &mb.tuples, c)?;
    let value_ssw = if fqe.values.ncols() == 0 {
        Vec::new()
    } else {
        ssw_of(&fqe.reference, &fqe.values, &mb.reference, &mb.values, c)?.estimate
    };
    // alpha (the model-based weight) at every rollout state, from the full ensembles.
    let alpha: Vec<Scalar> = if index.is_empty() {
        Vec::new()
    } else {
        ssw_of(&fqe.reference, &fqe.rollout, &mb.reference, &mb.rollout, c)?.methods[1]
            .weight
            .clone()
    };
    let n = fqe.tuples.ncols();
    let mut sswpr_est = vec![Vec::with_capacity(n); ks.len()];
    let mut weight_sums: Vec<Vec<Scalar>> = ks.iter().map(|&k| vec![0.0; k]).collect();
    // `q` indexes every member's paths and offsets, not one slice.
    #[allow(clippy::needless_range_loop)]
    for q in 0..n {
        let rollouts: Vec<PartialRollout> = (0..members)
            .map(|i| {
                let p = &paths[i][q];
                let off = index.offsets[i][q];
                // Every recorded step (the longest horizon); shorter ones read a prefix.
                let steps = p.discounted_rewards.len();
                let mut r = PartialRollout {
                    discounted_rewards: p.discounted_rewards.clone(),
                    ended_at: p.ended_at,
                    alpha: vec![0.0; steps],
                    fqe: vec![0.0; steps * members],
                    mb: vec![0.0; steps * members],
                };
                for t in 0..p.states.len().min(steps) {
                    r.alpha[t] = alpha[off + t];
                    for j in 0..members {
                        r.fqe[t * members + j] = fqe.rollout[(j, off + t)];
                        r.mb[t * members + j] = mb.rollout[(j, off + t)];
                    }
                }
                r
            })
            .collect();
        for (h, &k) in ks.iter().enumerate() {
            let e = sswpr(&rollouts, members, gamma, k)?;
            sswpr_est[h].push(e.estimate);
            for (s, w) in weight_sums[h].iter_mut().zip(&e.weights) {
                *s += w;
            }
        }
    }
    for w in weight_sums.iter_mut().flatten() {
        *w /= n.max(1) as Scalar;
    }
    Ok(Combination {
        ssw: on_tuples.estimate,
        u_fqe: on_tuples.methods[0].instability.clone(),
        u_mb: on_tuples.methods[1].instability.clone(),
        alpha: on_tuples.methods[1].weight.clone(),
        value_ssw,
        sswpr: sswpr_est,
        sswpr_weights: weight_sums,
    })
}
