//! The query sets of the protocol (docs/method.md §11) with their ground truth:
//! evaluation tuples drawn from the evaluation policy's own episodes, and the reset states
//! of a policy value. (SSW's reference sets are drawn from the behavior data by
//! [`Dataset::draw`](crate::data::Dataset::draw).)

use serde::{Deserialize, Serialize};

use super::config::ExperimentConfig;
use crate::data::collect;
use crate::env::Environment;
use crate::policy::rollout::{ground_truth, ground_truth_episodes};
use crate::policy::{Policy, PolicyScratch};
use crate::seed::{Streams, stream};
use crate::states::{Queries, States};
use crate::{Result, Scalar};

/// An evaluation policy's tuples `(s, a)` and their ground-truth Q.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TupleSet {
    /// Tuple states.
    pub states: States,
    /// Tuple actions.
    pub actions: Vec<usize>,
    /// Ground truth per tuple.
    pub truth: Vec<Scalar>,
    /// Length of each tuple's true episode from the tuple on (mean over repeats).
    pub truth_steps: Vec<Scalar>,
}

/// The (reset state, action) queries of a policy value: each reset state with the
/// policy's action there.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ValueSet {
    /// Reset states.
    pub states: States,
    /// `pi_e(s0)` per reset state.
    pub actions: Vec<usize>,
    /// Ground-truth Q per query.
    pub truth: Vec<Scalar>,
}

impl TupleSet {
    /// The tuples as queries.
    pub fn queries(&self) -> Queries<'_> {
        Queries {
            states: &self.states,
            actions: &self.actions,
        }
    }
}

impl ValueSet {
    /// The reset states with their actions, as queries.
    pub fn queries(&self) -> Queries<'_> {
        Queries {
            states: &self.states,
            actions: &self.actions,
        }
    }

    /// `v(pi_e)` from per-query Q estimates: `mean_s0 Q(s0, pi_e(s0))`.
    pub fn value(&self, q: &[Scalar]) -> Scalar {
        q.iter().sum::<Scalar>() / self.states.len().max(1) as Scalar
    }
}

/// `config.tuples` tuples from `config.tuple_episodes` episodes of `policy` (streams
/// `"<label>"` and `"<label>/draw"`), with ground truth (streams `truth_label`).
pub fn tuple_set(
    env: &dyn Environment,
    policy: &dyn Policy,
    config: &ExperimentConfig,
    seed: u64,
    (label, truth_label): (&str, &str),
) -> Result<TupleSet> {
    let d = collect(env, policy, config.tuple_episodes, seed, label)?;
    let drawn = d.draw(config.tuples, seed, &format!("{label}/draw"));
    let truth = ground_truth_episodes(
        env,
        policy,
        drawn.queries(),
        config.gamma,
        config.truth_repeats,
        Streams::new(seed, truth_label),
    )?;
    Ok(TupleSet {
        states: drawn.states,
        actions: drawn.actions,
        truth: truth.q,
        truth_steps: truth.steps,
    })
}

/// `config.tuples` reset states `s0`, each with the action `pi_e(s0)` (drawn from the
/// stream `"<label>/action/<i>"` when the policy is stochastic), and ground truth: the
/// queries of the policy value `mean Q(s0, pi_e(s0))` (docs/method.md §11).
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
    let mut states = States::zeros(d, n);
    for i in 0..n {
        env.reset(&mut rng, states.row_mut(i));
    }
    let action_label = format!("{label}/action");
    let action_streams = Streams::new(seed, &action_label);
    let mut rngs: Vec<_> = (0..n).map(|i| action_streams.item(i)).collect();
    let mut actions = vec![0; n];
    policy.act(
        states.view(),
        &mut rngs,
        &mut PolicyScratch::default(),
        &mut actions,
    )?;
    let truth = ground_truth(
        env,
        policy,
        Queries {
            states: &states,
            actions: &actions,
        },
        config.gamma,
        config.truth_repeats,
        Streams::new(seed, &format!("{label}/truth")),
    )?;
    Ok(ValueSet {
        states,
        actions,
        truth,
    })
}
