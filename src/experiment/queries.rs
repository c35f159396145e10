//! The query sets of the protocol (SPEC 11) with their ground truth: evaluation tuples
//! drawn from the evaluation policy's own episodes, the reset states of a policy value,
//! and SSW's reference set drawn from the behavior data.

use faer::Mat;
use rand::seq::SliceRandom;
use serde::{Deserialize, Serialize};

use super::config::ExperimentConfig;
use crate::data::{Dataset, collect};
use crate::env::Environment;
use crate::policy::rollout::ground_truth;
use crate::policy::{Policy, PolicyScratch};
use crate::seed::stream;
use crate::{Result, Scalar};

/// An evaluation policy's tuples `(s, a)` and their ground-truth Q.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TupleSet {
    /// Tuple states.
    pub states: Vec<Vec<Scalar>>,
    /// Tuple actions.
    pub actions: Vec<usize>,
    /// Ground truth per tuple.
    pub truth: Vec<Scalar>,
}

/// The (reset state, action) queries of a policy value: each reset state with the
/// policy's action there.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ValueSet {
    /// Reset states.
    pub states: Vec<Vec<Scalar>>,
    /// `pi_e(s0)` per reset state.
    pub actions: Vec<usize>,
    /// Ground-truth Q per query.
    pub truth: Vec<Scalar>,
}

impl ValueSet {
    /// `v(pi_e)` from per-query Q estimates: `mean_s0 Q(s0, pi_e(s0))`.
    pub fn value(&self, q: &[Scalar]) -> Scalar {
        q.iter().sum::<Scalar>() / self.states.len().max(1) as Scalar
    }
}

/// Draws `n` distinct transitions of `data` (all of them when there are fewer).
pub fn draw(data: &Dataset, n: usize, seed: u64, label: &str) -> (Vec<Vec<Scalar>>, Vec<usize>) {
    let mut idx: Vec<usize> = (0..data.len()).collect();
    idx.shuffle(&mut stream(seed, label));
    idx.truncate(n);
    (
        idx.iter().map(|&i| data.state(i).to_vec()).collect(),
        idx.iter().map(|&i| data.actions[i]).collect(),
    )
}

/// `config.tuples` tuples from `config.tuple_episodes` episodes of `policy` (streams
/// `"<label>"` and `"<label>/draw"`), with ground truth (stream `truth_label`).
pub fn tuple_set(
    env: &dyn Environment,
    policy: &dyn Policy,
    config: &ExperimentConfig,
    seed: u64,
    label: &str,
    truth_label: &str,
) -> Result<TupleSet> {
    let d = collect(env, policy, config.tuple_episodes, seed, label)?;
    let (states, actions) = draw(&d, config.tuples, seed, &format!("{label}/draw"));
    let truth = ground_truth(
        env,
        policy,
        &states,
        &actions,
        config.gamma,
        config.truth_repeats,
        seed,
        truth_label,
    )?;
    Ok(TupleSet {
        states,
        actions,
        truth,
    })
}

/// `config.tuples` reset states `s0`, each with the action `pi_e(s0)` (drawn from the
/// stream `"<label>/action/<i>"` when the policy is stochastic), and ground truth: the
/// queries of SPEC 11's policy value `mean Q(s0, pi_e(s0))`.
pub fn value_set(
    env: &dyn Environment,
    policy: &dyn Policy,
    config: &ExperimentConfig,
    seed: u64,
    label: &str,
) -> Result<ValueSet> {
    let d = env.state_dim();
    let n = config.tuples;
    let mut rng = stream(seed, &format!("{label}/reset"));
    let states: Vec<Vec<Scalar>> = (0..n)
        .map(|_| {
            let mut s = vec![0.0; d];
            env.reset(&mut rng, &mut s);
            s
        })
        .collect();
    let m = Mat::from_fn(n, d, |i, j| states[i][j]);
    let mut rngs: Vec<_> = (0..n)
        .map(|i| stream(seed, &format!("{label}/action/{i}")))
        .collect();
    let mut actions = vec![0; n];
    policy.act(
        m.as_ref(),
        &mut rngs,
        &mut PolicyScratch::default(),
        &mut actions,
    );
    let truth = ground_truth(
        env,
        policy,
        &states,
        &actions,
        config.gamma,
        config.truth_repeats,
        seed,
        &format!("{label}/truth"),
    )?;
    Ok(ValueSet {
        states,
        actions,
        truth,
    })
}
