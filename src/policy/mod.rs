//! Policies (discrete ones, and continuous-action [`actor`]s) and everything that runs them on the true environment: batched lockstep
//! rollouts, Monte Carlo values from reset, ground-truth returns from any (state,
//! action), and the DQN training that produces the paper's policies.
//!
//! A [`Policy`] acts on a batch of raw (unscaled) states at once; stochastic policies
//! draw from a random stream the caller gives each episode, so results depend only on
//! seeds, never on batching or thread count.

use faer::MatRef;
use rand::RngExt;
use serde::{Deserialize, Serialize};

use crate::nn::{Network, Predictor};
use crate::scaling::FeatureScaler;
use crate::seed::Rng;
use crate::{Error, Result, Scalar};

pub mod actor;
pub mod behavior;
pub mod callback;
pub mod continuous_rollout;
pub mod density;
pub mod dqn;
pub mod fixtures;
#[cfg(feature = "json")]
pub mod process;
pub mod roles;
pub mod rollout;

pub use actor::{Actor, ActorSpec, ContinuousPolicy, LogStd, Squash, draw_actions};
pub use density::ActionDensity;
pub use roles::Role;

/// Reusable buffers for a policy's forward passes.
#[derive(Debug, Default)]
pub struct PolicyScratch {
    predictor: Predictor,
    scaled: Vec<Scalar>,
    actions: Vec<usize>,
    /// A continuous actor's raw outputs.
    raw: Vec<Scalar>,
    /// A Gaussian actor's standard normal draws.
    noise: Vec<Scalar>,
}

/// Chooses actions for states.
pub trait Policy: Send + Sync + std::fmt::Debug {
    /// Number of actions it chooses among.
    fn n_actions(&self) -> usize;

    /// Writes an action for each row of `states` into `out`; stochastic choices for row
    /// `i` draw from `rngs[i]` (one stream per episode).
    ///
    /// # Errors
    /// If the policy cannot answer (a policy served by another process that crashed,
    /// answered wrongly or stayed silent); in-process networks never fail.
    fn act(
        &self,
        states: MatRef<'_, Scalar>,
        rngs: &mut [Rng],
        scratch: &mut PolicyScratch,
        out: &mut [usize],
    ) -> Result<()>;

    /// Whether the policy never draws random numbers.
    fn is_deterministic(&self) -> bool;

    /// The probability of each action for each row of `states`, written row-major into
    /// `out` (`rows x n_actions`). FQE's targets take the expectation over these.
    ///
    /// # Errors
    /// As [`act`](Self::act).
    fn probabilities(
        &self,
        states: MatRef<'_, Scalar>,
        scratch: &mut PolicyScratch,
        out: &mut [Scalar],
    ) -> Result<()>;

    /// `ln pi(actions[i] | states[i])` per row: what importance sampling weighs a logged
    /// action by. By default from [`probabilities`](Self::probabilities); a program
    /// (`--policy-command`) is asked by the protocol's probability request.
    ///
    /// # Errors
    /// As [`act`](Self::act).
    ///
    /// # Panics
    /// If an action is not below [`n_actions`](Self::n_actions).
    fn action_log_probs(
        &self,
        states: MatRef<'_, Scalar>,
        actions: &[usize],
        scratch: &mut PolicyScratch,
    ) -> Result<ActionDensity> {
        let k = self.n_actions();
        let mut probs = vec![0.0; states.nrows() * k];
        self.probabilities(states, scratch, &mut probs)?;
        let logs = actions
            .iter()
            .enumerate()
            .map(|(i, &a)| probs[i * k + a].ln())
            .collect();
        Ok(ActionDensity::Values(logs))
    }
}

/// The uniformly random policy.
#[derive(Clone, Copy, Debug)]
pub struct UniformRandom {
    /// Number of actions.
    pub n_actions: usize,
}

impl Policy for UniformRandom {
    fn n_actions(&self) -> usize {
        self.n_actions
    }
    fn act(
        &self,
        states: MatRef<'_, Scalar>,
        rngs: &mut [Rng],
        _: &mut PolicyScratch,
        out: &mut [usize],
    ) -> Result<()> {
        for (o, rng) in out.iter_mut().zip(rngs.iter_mut()).take(states.nrows()) {
            *o = rng.random_range(0..self.n_actions);
        }
        Ok(())
    }
    fn is_deterministic(&self) -> bool {
        false
    }
    fn probabilities(
        &self,
        states: MatRef<'_, Scalar>,
        _: &mut PolicyScratch,
        out: &mut [Scalar],
    ) -> Result<()> {
        let p = 1.0 / self.n_actions as Scalar;
        out[..states.nrows() * self.n_actions].fill(p);
        Ok(())
    }
}

/// A DQN Q-network acting greedily, mixed with a uniformly random action with
/// probability `epsilon` (docs/method.md §4: 0 for evaluation policies, 0.25 for behavior ones).
///
/// Ties in the greedy choice go to the lowest action index.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct QPolicy {
    /// The Q-network (inputs are scaled states).
    pub net: Network,
    /// The input scaling of the environment the network was trained on.
    pub scaler: FeatureScaler,
    /// Probability of a uniformly random action instead of the greedy one.
    pub epsilon: Scalar,
}

impl QPolicy {
    /// A policy from a network, validating widths and `epsilon`.
    pub fn new(net: Network, scaler: FeatureScaler, epsilon: Scalar) -> Result<Self> {
        if net.inputs() != scaler.dim() {
            return Err(Error::shape(
                "policy network input",
                format!("{} state features", scaler.dim()),
                net.inputs(),
            ));
        }
        if !(0.0..=1.0).contains(&epsilon) {
            return Err(Error::config(
                "epsilon",
                format!("must lie in [0, 1], got {epsilon}"),
            ));
        }
        Ok(QPolicy {
            net,
            scaler,
            epsilon,
        })
    }

    /// The same network with another `epsilon`.
    pub fn with_epsilon(&self, epsilon: Scalar) -> Result<Self> {
        QPolicy::new(self.net.clone(), self.scaler.clone(), epsilon)
    }

    /// Greedy actions for every row of `states` (raw states).
    pub fn greedy(
        &self,
        states: MatRef<'_, Scalar>,
        scratch: &mut PolicyScratch,
        out: &mut [usize],
    ) {
        greedy_actions(&self.net, &self.scaler, states, scratch, out);
    }
}

/// Greedy actions of a Q-network for every row of raw `states`: scale, forward, argmax
/// (ties to the lowest index).
///
/// # Panics
/// If the network's input width is not the states' width (callers construct both from
/// one environment).
pub(crate) fn greedy_actions(
    net: &Network,
    scaler: &FeatureScaler,
    states: MatRef<'_, Scalar>,
    scratch: &mut PolicyScratch,
    out: &mut [usize],
) {
    let (rows, d) = (states.nrows(), states.ncols());
    scratch.scaled.resize(rows * d, 0.0);
    for j in 0..d {
        for i in 0..rows {
            scratch.scaled[j * rows + i] = scaler.scale(j, states[(i, j)]);
        }
    }
    let x = MatRef::from_column_major_slice(&scratch.scaled, rows, d);
    let q = scratch
        .predictor
        .predict(net, x)
        .expect("policy network width matches the environment's states");
    for (i, o) in out.iter_mut().enumerate().take(rows) {
        let mut best = 0;
        for a in 1..q.ncols() {
            if q[(i, a)] > q[(i, best)] {
                best = a;
            }
        }
        *o = best;
    }
}

impl Policy for QPolicy {
    fn n_actions(&self) -> usize {
        self.net.outputs()
    }

    fn act(
        &self,
        states: MatRef<'_, Scalar>,
        rngs: &mut [Rng],
        scratch: &mut PolicyScratch,
        out: &mut [usize],
    ) -> Result<()> {
        self.greedy(states, scratch, out);
        if self.epsilon > 0.0 {
            let n = self.n_actions();
            for (o, rng) in out.iter_mut().zip(rngs.iter_mut()).take(states.nrows()) {
                // One uniform draw per decision, then an action only when it explores.
                if rng.random::<Scalar>() < self.epsilon {
                    *o = rng.random_range(0..n);
                }
            }
        }
        Ok(())
    }

    fn is_deterministic(&self) -> bool {
        self.epsilon == 0.0
    }

    fn probabilities(
        &self,
        states: MatRef<'_, Scalar>,
        scratch: &mut PolicyScratch,
        out: &mut [Scalar],
    ) -> Result<()> {
        let (rows, n) = (states.nrows(), self.n_actions());
        let mut greedy = std::mem::take(&mut scratch.actions);
        greedy.resize(rows, 0);
        self.greedy(states, scratch, &mut greedy);
        let explore = self.epsilon / n as Scalar;
        for (i, &g) in greedy.iter().enumerate() {
            let row = &mut out[i * n..(i + 1) * n];
            row.fill(explore);
            row[g] += 1.0 - self.epsilon;
        }
        scratch.actions = greedy;
        Ok(())
    }
}
