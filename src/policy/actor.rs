//! Continuous-action policies: the [`ContinuousPolicy`] trait and the [`Actor`], an MLP
//! whose output becomes an action in the task's box by the conventions actors are
//! trained with.
//!
//! An actor's network reads the (normalised) state and outputs `k` values per row (the
//! action dimensions), or `2k` when its log standard deviation depends on the state
//! (the mean first, then the log-std). Its [`Squash`] maps a raw value into the box:
//!
//! - [`Squash::Tanh`] (TD3, DDPG, SAC): `low + (tanh(x) + 1) / 2 * (high - low)`, which
//!   for symmetric bounds is `max_action * tanh(x)`;
//! - [`Squash::Clip`] (a linear output; PPO's Gaussian): `x` clipped to `[low, high]`.
//!
//! A deterministic actor squashes its output; a Gaussian one ([`LogStd`]) squashes
//! `mean + exp(log_std) * eps` with `eps` standard normal, drawn from the episode's own
//! stream, one value per dimension in dimension order, so every draw depends only on the
//! seeds. (A row's action can differ in its last bits with the rows batched beside it,
//! as the batched product sums in another order; callers batch by rule, never by
//! thread, so results do not depend on the thread count.)

use faer::MatRef;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use super::PolicyScratch;
use super::density::ActionDensity;
use crate::env::ActionBox;
use crate::nn::Network;
use crate::scaling::FeatureScaler;
use crate::seed::Rng;
use crate::{Error, Result, Scalar};

/// Chooses continuous actions for states.
pub trait ContinuousPolicy: Send + Sync + std::fmt::Debug {
    /// Number of action dimensions.
    fn action_dim(&self) -> usize;

    /// Writes an action for each row of `states` into `out`, row-major (`rows x
    /// action_dim`); stochastic choices for row `i` draw from `rngs[i]` (one stream per
    /// episode).
    ///
    /// # Errors
    /// If the policy cannot answer (a program that crashed or answered wrongly);
    /// in-process actors never fail.
    fn act(
        &self,
        states: MatRef<'_, Scalar>,
        rngs: &mut [Rng],
        scratch: &mut PolicyScratch,
        out: &mut [Scalar],
    ) -> Result<()>;

    /// Whether the policy never draws random numbers.
    fn is_deterministic(&self) -> bool;

    /// Its mean output before the squash into the box, row-major (`rows x action_dim`),
    /// in units where the squash saturates gently: tanh's input for [`Squash::Tanh`],
    /// the distance from the box's centre in half-widths for [`Squash::Clip`]. `None`
    /// where the policy does not show it (a program answers with actions only).
    fn pre_squash(
        &self,
        _states: MatRef<'_, Scalar>,
        _scratch: &mut PolicyScratch,
    ) -> Option<Vec<Scalar>> {
        None
    }

    /// The policy's log-density of each row of `actions` (row-major, `rows x
    /// action_dim`) at the same row of `states`, what importance sampling weighs a
    /// logged action by; [`ActionDensity::Unavailable`] with the reason where the policy
    /// has none (a deterministic policy; a program that declines the probability
    /// request).
    ///
    /// # Errors
    /// If the policy fails.
    fn log_density(
        &self,
        _states: MatRef<'_, Scalar>,
        _actions: &[Scalar],
        _scratch: &mut PolicyScratch,
    ) -> Result<ActionDensity> {
        Ok(ActionDensity::Unavailable(
            "the policy answers with actions only, not their densities".into(),
        ))
    }
}

/// How far inside `[-1, 1]` a logged action is moved before `atanh`, so that an action on
/// the box's edge (float rounding of `tanh` at large inputs) has a finite density.
const TANH_EDGE: Scalar = 1e-6;

/// `ln N(x; mean, exp(log_std)^2)`.
fn normal_log_density(x: Scalar, mean: Scalar, log_std: Scalar) -> Scalar {
    let z = (x - mean) / log_std.exp();
    -0.5 * z * z - log_std - 0.5 * (2.0 * std::f64::consts::PI as Scalar).ln()
}

/// Rows asked of a policy at once by [`draw_actions`].
const DRAW_BLOCK: usize = 4096;

/// `samples` draws of `policy`'s action at each of `n` states of `d` features
/// (`state(i)` is state `i`): row `i * samples + j` of the result is state `i`'s draw
/// `j`, drawn from `rng(i * samples + j)`. The policy is asked in blocks of 4096 rows,
/// so a row's batch (and so the last bits of a Gaussian actor's action) depends only on
/// its index.
///
/// # Errors
/// If the policy fails.
pub fn draw_actions<'s>(
    policy: &dyn ContinuousPolicy,
    (n, d): (usize, usize),
    state: impl Fn(usize) -> &'s [Scalar],
    samples: usize,
    mut rng: impl FnMut(usize) -> Rng,
) -> Result<crate::states::States> {
    let k = policy.action_dim();
    let rows = n * samples;
    let mut out = crate::states::States::zeros(k, rows);
    let mut scratch = PolicyScratch::default();
    for start in (0..rows).step_by(DRAW_BLOCK) {
        let len = DRAW_BLOCK.min(rows - start);
        let states = faer::Mat::from_fn(len, d, |r, c| state((start + r) / samples)[c]);
        let mut rngs: Vec<Rng> = (start..start + len).map(&mut rng).collect();
        let block = &mut out.as_mut_slice()[start * k..(start + len) * k];
        policy.act(states.as_ref(), &mut rngs, &mut scratch, block)?;
    }
    Ok(out)
}

/// How an actor's raw output becomes a value within the action bounds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Squash {
    /// `tanh`, scaled from `[-1, 1]` onto the bounds.
    Tanh,
    /// Clipped to the bounds.
    Clip,
}

impl Squash {
    /// Both conventions.
    pub const ALL: [Squash; 2] = [Squash::Tanh, Squash::Clip];

    /// The name in files and messages.
    pub fn name(self) -> &'static str {
        match self {
            Squash::Tanh => "tanh",
            Squash::Clip => "clip",
        }
    }
}

impl std::fmt::Display for Squash {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Squash {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        Squash::ALL
            .into_iter()
            .find(|q| q.name() == s)
            .ok_or_else(|| {
                Error::config(
                    "action_squash",
                    format!("{s:?} is not one of \"tanh\", \"clip\""),
                )
            })
    }
}

/// An actor's exploration noise.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LogStd {
    /// No noise: the squashed output is the action.
    Deterministic,
    /// A Gaussian with a log standard deviation per dimension that does not depend on
    /// the state (PPO's `log_std` parameter).
    Fixed(Vec<Scalar>),
    /// A Gaussian whose log standard deviation is the network's second `k` outputs,
    /// clamped to `[min, max]` (SAC clamps to `[-20, 2]`).
    FromNetwork {
        /// Smallest log-std.
        min: Scalar,
        /// Largest log-std.
        max: Scalar,
    },
}

/// An actor as saved in ssw's own JSON: the network, its input scaling, the squash and
/// the noise; the bounds come from the task it is loaded for.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActorSpec {
    /// The network (inputs are states mapped by `scaler`).
    pub net: Network,
    /// The input scaling.
    pub scaler: FeatureScaler,
    /// How a raw value becomes an action.
    pub squash: Squash,
    /// The noise.
    pub log_std: LogStd,
}

/// An actor checked against an action box (see the [module documentation](self)).
#[derive(Clone, Debug, PartialEq)]
pub struct Actor {
    spec: ActorSpec,
    bounds: ActionBox,
}

impl Actor {
    /// An actor for actions in `bounds`.
    ///
    /// # Errors
    /// If the network does not read the scaler's width, its outputs are not `k`
    /// (deterministic, fixed log-std) or `2k` (log-std from the network) for the box's
    /// `k` dimensions, a fixed log-std has another length or a value that is not
    /// finite, or the clamp range is not finite with `min <= max`.
    pub fn new(spec: ActorSpec, bounds: ActionBox) -> Result<Self> {
        let k = bounds.dim();
        if spec.net.inputs() != spec.scaler.dim() {
            return Err(Error::shape(
                "actor network input",
                format!("{} state features", spec.scaler.dim()),
                spec.net.inputs(),
            ));
        }
        let outputs = match &spec.log_std {
            LogStd::Deterministic => k,
            LogStd::Fixed(v) => {
                if v.len() != k || v.iter().any(|s| !s.is_finite()) {
                    return Err(Error::config(
                        "log_std",
                        format!("needs {k} finite values, one per action dimension"),
                    ));
                }
                k
            }
            LogStd::FromNetwork { min, max } => {
                if !(min.is_finite() && max.is_finite() && min <= max) {
                    return Err(Error::config(
                        "log_std_min, log_std_max",
                        format!("need finite values with min <= max, got {min} and {max}"),
                    ));
                }
                2 * k
            }
        };
        if spec.net.outputs() != outputs {
            return Err(Error::shape(
                "actor network output",
                format!(
                    "{outputs} values ({k} action dimensions{})",
                    if outputs == k {
                        ""
                    } else {
                        ", then as many log-stds"
                    }
                ),
                spec.net.outputs(),
            ));
        }
        Ok(Actor { spec, bounds })
    }

    /// What the actor was built from.
    pub fn spec(&self) -> &ActorSpec {
        &self.spec
    }

    /// The action bounds.
    pub fn bounds(&self) -> &ActionBox {
        &self.bounds
    }

    /// The actor's raw outputs for raw `states`: scaled, forward, row-major into
    /// `out` (`rows x outputs`), which is resized.
    fn raw(&self, states: MatRef<'_, Scalar>, scratch: &mut PolicyScratch, out: &mut Vec<Scalar>) {
        let (rows, d) = (states.nrows(), states.ncols());
        scratch.scaled.resize(rows * d, 0.0);
        for j in 0..d {
            for i in 0..rows {
                scratch.scaled[j * rows + i] = self.spec.scaler.scale(j, states[(i, j)]);
            }
        }
        let x = MatRef::from_column_major_slice(&scratch.scaled, rows, d);
        let q = scratch
            .predictor
            .predict(&self.spec.net, x)
            .expect("Actor::new checked the network's input width against the scaler");
        let cols = q.ncols();
        out.resize(rows * cols, 0.0);
        for i in 0..rows {
            for c in 0..cols {
                out[i * cols + c] = q[(i, c)];
            }
        }
    }

    /// Actions for `states` given the standard normal noise `eps` (row-major `rows x k`;
    /// ignored by a deterministic actor): what [`ContinuousPolicy::act`] computes after
    /// its draws. Exposed so conventions can be checked against a framework's actor.
    ///
    /// # Panics
    /// If `states` do not have the actor's input width, or `eps` or `out` hold fewer
    /// than `rows x k` values.
    #[track_caller]
    pub fn act_with_noise(
        &self,
        states: MatRef<'_, Scalar>,
        eps: &[Scalar],
        scratch: &mut PolicyScratch,
        out: &mut [Scalar],
    ) {
        let (rows, k) = (states.nrows(), self.bounds.dim());
        let mut raw = std::mem::take(&mut scratch.raw);
        self.raw(states, scratch, &mut raw);
        let cols = raw.len().checked_div(rows).unwrap_or(0);
        for i in 0..rows {
            for j in 0..k {
                let mean = raw[i * cols + j];
                let x = match &self.spec.log_std {
                    LogStd::Deterministic => mean,
                    LogStd::Fixed(s) => mean + s[j].exp() * eps[i * k + j],
                    LogStd::FromNetwork { min, max } => {
                        mean + raw[i * cols + k + j].clamp(*min, *max).exp() * eps[i * k + j]
                    }
                };
                out[i * k + j] = match self.spec.squash {
                    Squash::Tanh => self.bounds.unscale(j, x.tanh()),
                    Squash::Clip => x.clamp(self.bounds.low()[j], self.bounds.high()[j]),
                };
            }
        }
        scratch.raw = raw;
    }
}

impl ContinuousPolicy for Actor {
    fn action_dim(&self) -> usize {
        self.bounds.dim()
    }

    fn act(
        &self,
        states: MatRef<'_, Scalar>,
        rngs: &mut [Rng],
        scratch: &mut PolicyScratch,
        out: &mut [Scalar],
    ) -> Result<()> {
        let (rows, k) = (states.nrows(), self.bounds.dim());
        let mut eps = std::mem::take(&mut scratch.noise);
        eps.resize(if self.is_deterministic() { 0 } else { rows * k }, 0.0);
        for (row, rng) in eps.chunks_exact_mut(k.max(1)).zip(rngs.iter_mut()) {
            for e in row {
                *e = StandardNormal.sample(rng);
            }
        }
        self.act_with_noise(states, &eps, scratch, out);
        scratch.noise = eps;
        Ok(())
    }

    fn is_deterministic(&self) -> bool {
        self.spec.log_std == LogStd::Deterministic
    }

    fn pre_squash(
        &self,
        states: MatRef<'_, Scalar>,
        scratch: &mut PolicyScratch,
    ) -> Option<Vec<Scalar>> {
        let (rows, k) = (states.nrows(), self.bounds.dim());
        let mut raw = Vec::new();
        self.raw(states, scratch, &mut raw);
        let cols = raw.len().checked_div(rows).unwrap_or(0);
        let mut out = vec![0.0; rows * k];
        for i in 0..rows {
            for j in 0..k {
                let x = raw[i * cols + j];
                out[i * k + j] = match self.spec.squash {
                    Squash::Tanh => x,
                    Squash::Clip => {
                        let (lo, hi) = (self.bounds.low()[j], self.bounds.high()[j]);
                        (x - 0.5 * (lo + hi)) / (0.5 * (hi - lo))
                    }
                };
            }
        }
        Some(out)
    }

    /// The Gaussian's density of each action, through the squash: for `tanh`, the
    /// density of `x = atanh(u)` (`u` the action scaled onto `[-1, 1]`, kept within
    /// `1e-6` of the edges) times the Jacobian `1 / ((1 - u^2) (high - low) / 2)`; for a
    /// clip, the Gaussian's density inside the box, and no density at all when an action
    /// lies on a bound (a clipped Gaussian has an atom there).
    fn log_density(
        &self,
        states: MatRef<'_, Scalar>,
        actions: &[Scalar],
        scratch: &mut PolicyScratch,
    ) -> Result<ActionDensity> {
        let (rows, k) = (states.nrows(), self.bounds.dim());
        if self.is_deterministic() {
            return Ok(ActionDensity::Unavailable(
                "a deterministic actor has no density: importance sampling needs a \
                 stochastic policy"
                    .into(),
            ));
        }
        let (lo, hi) = (self.bounds.low(), self.bounds.high());
        if self.spec.squash == Squash::Clip {
            let on_bound = actions
                .chunks_exact(k)
                .filter(|a| a.iter().enumerate().any(|(j, &v)| v <= lo[j] || v >= hi[j]))
                .count();
            if on_bound > 0 {
                return Ok(ActionDensity::Unavailable(format!(
                    "{on_bound} logged action(s) lie on a bound of the box, where the \
                     clipped Gaussian actor has an atom, not a density"
                )));
            }
        }
        let mut raw = Vec::new();
        self.raw(states, scratch, &mut raw);
        let cols = raw.len().checked_div(rows).unwrap_or(0);
        let mut out = vec![0.0; rows];
        for (i, total) in out.iter_mut().enumerate() {
            for j in 0..k {
                let mean = raw[i * cols + j];
                let log_std = match &self.spec.log_std {
                    LogStd::Fixed(s) => s[j],
                    LogStd::FromNetwork { min, max } => raw[i * cols + k + j].clamp(*min, *max),
                    // Handled above: a deterministic actor has no density.
                    LogStd::Deterministic => unreachable!("deterministic actors return early"),
                };
                let a = actions[i * k + j];
                *total += match self.spec.squash {
                    Squash::Clip => normal_log_density(a, mean, log_std),
                    Squash::Tanh => {
                        let u = self
                            .bounds
                            .scale(j, a)
                            .clamp(-1.0 + TANH_EDGE, 1.0 - TANH_EDGE);
                        normal_log_density(u.atanh(), mean, log_std)
                            - (1.0 - u * u).ln()
                            - (0.5 * (hi[j] - lo[j])).ln()
                    }
                };
            }
        }
        Ok(ActionDensity::Values(out))
    }
}
