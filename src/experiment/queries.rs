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

/// The (reset state, action) queries of a policy value: each reset state with every
/// action the policy takes there with positive probability, weighted by it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ValueSet {
    /// Number of reset states.
    pub n_states: usize,
    /// Query states (a reset state repeats once per action).
    pub states: Vec<Vec<Scalar>>,
    /// Query actions.
    pub actions: Vec<usize>,
    /// `pi_e(a | s0)` per query.
    pub weights: Vec<Scalar>,
    /// Ground-truth Q per query.
    pub truth: Vec<Scalar>,
}

impl ValueSet {
    /// `v(pi_e)` from per-query Q estimates: `mean_s0 sum_a pi_e(a | s0) Q(s0, a)`.
    pub fn value(&self, q: &[Scalar]) -> Scalar {
        self.weights
            .iter()
            .zip(q)
            .map(|(w, q)| w * q)
            .sum::<Scalar>()
            / self.n_states as Scalar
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

/// `config.tuples` reset states with every action `policy` can take there, and
/// ground truth.
pub fn value_set(
    env: &dyn Environment,
    policy: &dyn Policy,
    config: &ExperimentConfig,
    seed: u64,
    label: &str,
) -> Result<ValueSet> {
    let (d, n_act) = (env.state_dim(), env.n_actions());
    let n = config.tuples;
    let mut rng = stream(seed, &format!("{label}/reset"));
    let starts: Vec<Vec<Scalar>> = (0..n)
        .map(|_| {
            let mut s = vec![0.0; d];
            env.reset(&mut rng, &mut s);
            s
        })
        .collect();
    let mut probs = vec![0.0; n * n_act];
    let m = Mat::from_fn(n, d, |i, j| starts[i][j]);
    policy.probabilities(m.as_ref(), &mut PolicyScratch::default(), &mut probs);
    let (mut states, mut actions, mut weights) = (Vec::new(), Vec::new(), Vec::new());
    for (i, s) in starts.iter().enumerate() {
        for a in 0..n_act {
            let w = probs[i * n_act + a];
            if w > 0.0 {
                states.push(s.clone());
                actions.push(a);
                weights.push(w);
            }
        }
    }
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
        n_states: n,
        states,
        actions,
        weights,
        truth,
    })
}
