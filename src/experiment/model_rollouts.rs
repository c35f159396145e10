//! Model-based predictions on one evaluation's query sets: `Q_MB` of every member on
//! the tuples (recording each rollout's first `k_max` steps for SSWPR), on SSW's
//! reference set and on extra queries, then every member's `Q_MB` at every member's
//! partial-rollout states. A member's own values there are the tails of its rollouts;
//! only the other members roll out again, each in one lockstep batch.

use faer::Mat;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::combination::RolloutIndex;
use super::pipeline::Progress;
use crate::env::Task;
use crate::ope::{MbeEnsemble, ModelPath};
use crate::policy::Policy;
use crate::{Result, Scalar};

/// A `members x queries` matrix as rows (the stored form of predictions).
pub(crate) fn rows(m: &Mat<Scalar>) -> Vec<Vec<Scalar>> {
    (0..m.nrows())
        .map(|k| (0..m.ncols()).map(|i| m[(k, i)]).collect())
        .collect()
}

/// Rows back to a matrix (`0 x 0` for no rows).
pub(crate) fn mat(rows: &[Vec<Scalar>]) -> Mat<Scalar> {
    let n = rows.first().map_or(0, Vec::len);
    Mat::from_fn(rows.len(), n, |k, i| rows[k][i])
}

/// States (`d` features each) as a `states x d` matrix.
pub(crate) fn states_mat(states: &[Vec<Scalar>], d: usize) -> Mat<Scalar> {
    Mat::from_fn(states.len(), d, |i, j| states[i][j])
}

/// Model-based member predictions on one evaluation's query sets: the expensive
/// artifact of a run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MbPredictionSet {
    /// `members x tuples`.
    pub tuples: Vec<Vec<Scalar>>,
    /// Per member: share of clamped rewards on the tuples.
    pub clamped_share: Vec<Scalar>,
    /// `members x reference`.
    pub reference: Vec<Vec<Scalar>>,
    /// `members x value queries`.
    pub values: Vec<Vec<Scalar>>,
    /// `members x tuples`: each member's first `k_max` steps from each tuple.
    pub paths: Vec<Vec<ModelPath>>,
    /// `members x rollout states` ([`RolloutIndex`] order): every member's `Q_MB` at
    /// every member's rollout states.
    pub rollout: Vec<Vec<Scalar>>,
}

/// The query sets of one evaluation: `(states, actions)` each.
#[derive(Clone, Copy, Debug)]
pub struct QuerySets<'a> {
    /// Where SSW and SSWPR are wanted (partial rollouts are recorded from these).
    pub tuples: (&'a [Vec<Scalar>], &'a [usize]),
    /// SSW's reference set.
    pub reference: (&'a [Vec<Scalar>], &'a [usize]),
    /// Where SSW alone is wanted (may be empty).
    pub values: (&'a [Vec<Scalar>], &'a [usize]),
}

/// The model-based predictions of one evaluation (see [`MbPredictionSet`]), rolling
/// out under `policy` with discount `gamma` and recording `k_max` steps for SSWPR;
/// member rollouts draw from streams under `label`. Advances `progress` once per member
/// after the tuples' rollouts.
pub fn mb_prediction_set(
    env: &dyn Task,
    mbe: &MbeEnsemble,
    policy: &dyn Policy,
    sets: QuerySets<'_>,
    (gamma, k_max): (Scalar, usize),
    (seed, label): (u64, &str),
    progress: &dyn Progress,
) -> Result<MbPredictionSet> {
    let on_tuples = mbe.predict_recording(
        env,
        policy,
        sets.tuples.0,
        sets.tuples.1,
        gamma,
        seed,
        label,
        k_max,
    )?;
    let on_ref = mbe.predict(
        env,
        policy,
        sets.reference.0,
        sets.reference.1,
        gamma,
        seed,
        &format!("{label}/reference"),
    )?;
    let on_values = mbe.predict(
        env,
        policy,
        sets.values.0,
        sets.values.1,
        gamma,
        seed,
        &format!("{label}/values"),
    )?;
    let index = RolloutIndex::new(&on_tuples.paths);
    // Member j's Q_MB at every other member's rollout states (its own are the tails of
    // the rollouts just run).
    let rollout: Vec<Vec<Scalar>> = mbe
        .members
        .par_iter()
        .enumerate()
        .map(|(j, member)| {
            let others: Vec<usize> = (0..index.len()).filter(|&f| index.member[f] != j).collect();
            let states: Vec<Vec<Scalar>> =
                others.iter().map(|&f| index.states[f].clone()).collect();
            let actions: Vec<usize> = others.iter().map(|&f| index.actions[f]).collect();
            let q = member
                .q_values(
                    env,
                    policy,
                    &states,
                    &actions,
                    gamma,
                    seed,
                    &format!("{label}/sswpr/member{j}"),
                )?
                .q;
            let mut row = vec![0.0; index.len()];
            for (&f, v) in others.iter().zip(q) {
                row[f] = v;
            }
            for (q, p) in on_tuples.paths[j].iter().enumerate() {
                let off = index.offsets[j][q];
                row[off..off + p.tails.len()].copy_from_slice(&p.tails);
            }
            progress.advance();
            Ok(row)
        })
        .collect::<Result<_>>()?;
    Ok(MbPredictionSet {
        tuples: rows(&on_tuples.q),
        clamped_share: on_tuples.clamped_share,
        reference: rows(&on_ref.q),
        values: rows(&on_values.q),
        paths: on_tuples.paths,
        rollout,
    })
}
