//! Fitted Q evaluation (docs/method.md §6): a per-action residual Q-network regressed onto
//! one-step Bellman targets of the evaluation policy, from a frozen copy synced every
//! 100 steps, with the paper's stopping rule on held-out TD error.
//!
//! The target of a transition is `r + gamma (1 - done) sum_a pi(a | s') Q_target(s', a)`:
//! for a greedy policy that is the paper's `Q_target(s', pi(s'))`; for a stochastic one (a
//! behavior policy evaluated on its own data) it is the expectation, which is the Bellman
//! target of that policy (docs/method.md §14).

use faer::{Mat, MatRef};
use rand::RngExt;
use serde::{Deserialize, Serialize};

pub use super::fqe_rules::{FqeFloor, KeepRule};
pub use super::fqe_time::{FqeTime, StepInput};
use super::stopping::{Decision, StopReason, StopRule, StoppingRule};
use crate::checked::Checked;
use crate::data::Dataset;
use crate::nn::{AdamConfig, Float, Loss, NetSpec, Network, Predictor, Trainer, cast_into};
use crate::policy::{Policy, PolicyScratch};
use crate::scaling::FeatureScaler;
use crate::seed::Rng;
use crate::{Error, Result, Scalar};

/// FQE's hyperparameters (docs/method.md §6). `Default` is 2DWorld's (tolerance 0.001).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FqeConfig {
    /// Step budget.
    pub max_steps: usize,
    /// Minibatch size.
    pub batch: usize,
    /// Adam learning rate.
    pub lr: Scalar,
    /// Discount.
    pub gamma: Scalar,
    /// Steps between syncs of the target copy.
    pub target_every: usize,
    /// Steps between validation TD checks.
    pub check_every: usize,
    /// Tolerance of the moving-mean rule.
    pub tol: Scalar,
    /// Which stopping rule applies.
    pub rule: StopRule,
    /// Which checked network a member keeps. Written unless it is `lowest_td`, and read
    /// as `lowest_td` when absent: the rule of every configuration written before the
    /// option existed, whose keys and outputs it still reproduces.
    #[serde(
        default = "KeepRule::lowest_td",
        skip_serializing_if = "KeepRule::is_lowest_td"
    )]
    pub keep: KeepRule,
    /// A TD above this multiple of the lowest TD so far counts as divergence.
    pub diverge_factor: Scalar,
    /// The lowest TD used in that test (reward units): noise around a near-perfect fit
    /// is not divergence.
    pub diverge_floor: Scalar,
    /// Steps before which a member neither converges nor keeps a network (docs/method.md
    /// §14.23): the checks before it still count for divergence and its fallback. 0 (the
    /// paper's rule, and what a configuration without the field means) imposes nothing.
    #[serde(default, skip_serializing_if = "super::fqe_rules::is_zero")]
    pub min_steps: usize,
}

impl Default for FqeConfig {
    fn default() -> Self {
        FqeConfig {
            max_steps: 75_000,
            batch: 32,
            lr: 1e-3,
            gamma: 0.99,
            target_every: 100,
            check_every: 500,
            tol: 0.001,
            rule: StopRule::Paper,
            keep: KeepRule::default(),
            diverge_factor: 100.0,
            diverge_floor: 0.01,
            min_steps: 0,
        }
    }
}

impl FqeConfig {
    /// [`FqeFloor`] `floor` in steps for a task of `horizon` steps under this
    /// configuration's discount, target interval and budget (docs/method.md §14.23).
    pub fn floor_steps(&self, floor: FqeFloor, horizon: usize) -> usize {
        match floor {
            FqeFloor::Off => 0,
            FqeFloor::Horizon => {
                let tail = if self.gamma < 1.0 {
                    (0.01f64.ln() / self.gamma.ln()).ceil() as usize
                } else {
                    horizon
                };
                // The last check within the budget: a floor past it would leave no
                // check to keep a network from.
                let last_check = self.max_steps / self.check_every * self.check_every;
                (tail.min(horizon) * self.target_every).min(last_check)
            }
        }
    }

    /// Validates every field; fits take the result.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] naming the first field out of range.
    pub fn check(&self) -> Result<Checked<FqeConfig>> {
        for (name, v) in [
            ("fqe.max_steps", self.max_steps),
            ("fqe.batch", self.batch),
            ("fqe.target_every", self.target_every),
            ("fqe.check_every", self.check_every),
        ] {
            if v == 0 {
                return Err(Error::config(name, "must be at least 1"));
            }
        }
        if !(self.gamma > 0.0 && self.gamma <= 1.0) {
            return Err(Error::config("fqe.gamma", "must lie in (0, 1]"));
        }
        if !(self.tol.is_finite() && self.tol >= 0.0) {
            return Err(Error::config("fqe.tol", "must be finite and >= 0"));
        }
        if !(self.diverge_floor.is_finite() && self.diverge_floor >= 0.0) {
            return Err(Error::config(
                "fqe.diverge_floor",
                "must be finite and >= 0",
            ));
        }
        if self.min_steps > self.max_steps {
            let (n, max) = (self.min_steps, self.max_steps);
            let why = format!("{n} exceeds fqe.max_steps = {max}");
            return Err(Error::config("fqe.min_steps", why));
        }
        if self.diverge_factor.is_nan() || self.diverge_factor <= 1.0 {
            return Err(Error::config("fqe.diverge_factor", "must exceed 1"));
        }
        if let KeepRule::Within { factor } | KeepRule::RelativeWithin { factor } = self.keep
            && !(factor.is_finite() && factor >= 1.0)
        {
            return Err(Error::config(
                "fqe.keep",
                "a within factor must be at least 1",
            ));
        }
        AdamConfig::with_lr(self.lr).check()?;
        Ok(Checked::after_check(self.clone()))
    }
}

/// A stopping rule and a keep rule: when a member stops, and which network it keeps.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FqeRule {
    /// When to stop.
    pub stop: StopRule,
    /// Which checked network to keep.
    pub keep: KeepRule,
}

/// Transitions prepared for FQE: scaled inputs (in the networks' precision `T`) and what
/// the policy does at each next state, computed once.
///
/// For discrete actions the network reads the scaled state and has one output per
/// action; the target takes the expectation over the policy's next-action
/// probabilities. For a box of continuous actions ([`FqeData::continuous_in`]) the
/// network reads the scaled state followed by the scaled action and has one output; the
/// target is the mean of `Q(s', a'_j)` over `samples` draws `a'_j` of the policy at `s'`.
#[derive(Clone, Debug)]
pub struct FqeData<T: Float = f64> {
    /// Width of a network input row.
    pub(super) d: usize,
    /// Network outputs: one per discrete action, 1 for continuous actions.
    pub(super) n_actions: usize,
    /// Network input rows, row-major.
    pub(super) x: Vec<T>,
    /// The output each transition's `Q(s, a)` is read from (0 for continuous actions).
    pub(super) actions: Vec<usize>,
    pub(super) rewards: Vec<Scalar>,
    /// `1 - done`.
    pub(super) live: Vec<Scalar>,
    /// Next input rows, row-major, `samples` per transition.
    pub(super) next_x: Vec<T>,
    /// Next input rows per transition: 1 for discrete actions, the number of policy
    /// draws for continuous ones.
    pub(super) samples: usize,
    /// `pi(a | s')`, row-major `len x n_actions` (empty for continuous actions).
    pub(super) next_probs: Vec<Scalar>,
    /// The step input the rows end with, if any (docs/method.md §14.24).
    pub(super) steps: Option<StepInput>,
}

impl<T: Float> FqeData<T> {
    /// Ends the bootstrap at the transitions `ended` marks, as at a termination: their
    /// target is the reward alone (a next state at the horizon by the time feature,
    /// docs/method.md §14.22).
    ///
    /// # Errors
    /// If `ended` does not hold one flag per transition.
    pub fn end_bootstrap_at(&mut self, ended: &[bool]) -> Result<()> {
        if ended.len() != self.live.len() {
            return Err(Error::shape(
                "FQE ended flags",
                self.live.len(),
                ended.len(),
            ));
        }
        for (live, _) in self.live.iter_mut().zip(ended).filter(|(_, e)| **e) {
            *live = 0.0;
        }
        Ok(())
    }
}

impl FqeData<f64> {
    /// Prepares `data` for evaluating `policy`, scaling states with `scaler`, for networks
    /// in `f64` ([`new_in`](Self::new_in) for another precision).
    ///
    /// # Errors
    /// If the scaler's width is not the data's.
    pub fn new(data: &Dataset, scaler: &FeatureScaler, policy: &dyn Policy) -> Result<Self> {
        Self::new_in(data, scaler, policy)
    }

    /// [`with_next_probabilities_in`](FqeData::with_next_probabilities_in) for networks
    /// in `f64`.
    ///
    /// # Errors
    /// As [`with_next_probabilities_in`](FqeData::with_next_probabilities_in).
    pub fn with_next_probabilities(
        data: &Dataset,
        scaler: &FeatureScaler,
        n_actions: usize,
        next_probs: Vec<Scalar>,
    ) -> Result<Self> {
        Self::with_next_probabilities_in(data, scaler, n_actions, next_probs)
    }
}

impl<T: Float> FqeData<T> {
    /// Prepares `data` for evaluating `policy`, scaling states with `scaler`, for networks
    /// in precision `T`.
    ///
    /// # Errors
    /// If the scaler's width is not the data's.
    pub fn new_in(data: &Dataset, scaler: &FeatureScaler, policy: &dyn Policy) -> Result<Self> {
        let (d, n) = (data.state_dim(), data.len());
        if scaler.dim() != d {
            return Err(Error::shape("FQE data states", scaler.dim(), d));
        }
        let n_actions = policy.n_actions();
        let mut next_probs = vec![0.0; n * n_actions];
        let mut scratch = PolicyScratch::default();
        const BLOCK: usize = 4096;
        for start in (0..n).step_by(BLOCK) {
            let len = BLOCK.min(n - start);
            let states = Mat::from_fn(len, d, |r, c| data.next_state(start + r)[c]);
            policy.probabilities(
                states.as_ref(),
                &mut scratch,
                &mut next_probs[start * n_actions..(start + len) * n_actions],
            )?;
        }
        Self::with_next_probabilities_in(data, scaler, n_actions, next_probs)
    }

    /// Prepares `data` for evaluating a policy known only through its action
    /// probabilities at each transition's next state: `next_probs` is row-major
    /// `len x n_actions` (a policy given as a table of actions has one-hot rows).
    ///
    /// # Errors
    /// If the scaler's width is not the data's, `next_probs` has another length, or an
    /// action is out of range.
    pub fn with_next_probabilities_in(
        data: &Dataset,
        scaler: &FeatureScaler,
        n_actions: usize,
        next_probs: Vec<Scalar>,
    ) -> Result<Self> {
        let (d, n) = (data.state_dim(), data.len());
        if scaler.dim() != d {
            return Err(Error::shape("FQE data states", scaler.dim(), d));
        }
        if next_probs.len() != n * n_actions {
            return Err(Error::shape(
                "FQE next-action probabilities",
                n * n_actions,
                next_probs.len(),
            ));
        }
        if let Some(i) = data.actions.iter().position(|&a| a >= n_actions) {
            return Err(Error::input(
                format!("transition {i}"),
                format!(
                    "action {} out of range for {n_actions} actions",
                    data.actions[i]
                ),
            ));
        }
        let mut x = vec![T::ZERO; n * d];
        let mut next_x = vec![T::ZERO; n * d];
        let mut row = vec![0.0; d];
        for i in 0..n {
            scaler.scale_into(data.state(i), &mut row);
            cast_into(&row, &mut x[i * d..(i + 1) * d]);
            scaler.scale_into(data.next_state(i), &mut row);
            cast_into(&row, &mut next_x[i * d..(i + 1) * d]);
        }
        Ok(FqeData {
            d,
            n_actions,
            x,
            actions: data.actions.clone(),
            rewards: data.rewards.clone(),
            live: data
                .terminated
                .iter()
                .map(|&d| if d { 0.0 } else { 1.0 })
                .collect(),
            next_x,
            samples: 1,
            next_probs,
            steps: None,
        })
    }

    /// Prepares continuous-action `data` for FQE: inputs are the state scaled by
    /// `scaler` followed by the action scaled by `bounds`; `next_actions` holds
    /// `samples` draws of the policy's action at each transition's next state
    /// (transition `i`'s draws are rows `i * samples ..`; raw values).
    ///
    /// # Errors
    /// If the widths disagree, `samples` is 0, or `next_actions` does not hold `samples`
    /// rows per transition.
    pub fn continuous_in(
        data: &crate::data::ContinuousDataset,
        scaler: &FeatureScaler,
        bounds: &crate::env::ActionBox,
        next_actions: &crate::states::States,
        samples: usize,
    ) -> Result<Self> {
        let (d, k, n) = (data.state_dim(), data.action_dim(), data.len());
        if scaler.dim() != d {
            return Err(Error::shape("FQE data states", scaler.dim(), d));
        }
        if bounds.dim() != k || next_actions.width() != k {
            return Err(Error::shape("FQE actions", k, bounds.dim()));
        }
        if samples == 0 || next_actions.len() != n * samples {
            return Err(Error::shape(
                "FQE next-action draws",
                n * samples.max(1),
                next_actions.len(),
            ));
        }
        let w = d + k;
        let mut row = vec![0.0; w];
        let mut input = |state: &[Scalar], action: &[Scalar], out: &mut [T]| {
            scaler.scale_into(state, &mut row[..d]);
            for (j, &a) in action.iter().enumerate() {
                row[d + j] = bounds.scale(j, a);
            }
            cast_into(&row, out);
        };
        let mut x = vec![T::ZERO; n * w];
        let mut next_x = vec![T::ZERO; n * samples * w];
        for i in 0..n {
            input(
                data.state(i),
                data.actions.row(i),
                &mut x[i * w..(i + 1) * w],
            );
            for j in 0..samples {
                let r = i * samples + j;
                input(
                    data.next_state(i),
                    next_actions.row(r),
                    &mut next_x[r * w..(r + 1) * w],
                );
            }
        }
        Ok(FqeData {
            d: w,
            n_actions: 1,
            x,
            actions: vec![0; n],
            rewards: data.rewards.clone(),
            live: data
                .terminated
                .iter()
                .map(|&t| if t { 0.0 } else { 1.0 })
                .collect(),
            next_x,
            samples,
            next_probs: Vec::new(),
            steps: None,
        })
    }

    /// Number of transitions.
    pub fn len(&self) -> usize {
        self.actions.len()
    }

    /// Whether there are no transitions.
    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }

    fn rows(&self, src: &[T], idx: &[usize], out: &mut Mat<T>) {
        for (k, &i) in idx.iter().enumerate() {
            for j in 0..self.d {
                out[(k, j)] = src[i * self.d + j];
            }
        }
    }

    /// The next input rows of the transitions `idx` (`samples` each) into `out`.
    fn next_rows(&self, idx: &[usize], out: &mut Mat<T>) {
        let (w, m) = (self.d, self.samples);
        for (k, &i) in idx.iter().enumerate() {
            for s in 0..m {
                for j in 0..w {
                    out[(k * m + s, j)] = self.next_x[(i * m + s) * w + j];
                }
            }
        }
    }

    /// The next value of transition `i`, whose next rows start at row `row * samples`
    /// of `q`: `sum_a pi(a | s'_i) q[(row, a)]` for discrete actions, the mean of the
    /// draws' `Q` for continuous ones.
    fn expected(&self, i: usize, q: MatRef<'_, T>, row: usize) -> Scalar {
        if self.next_probs.is_empty() {
            let m = self.samples;
            let sum: Scalar = (0..m).map(|s| q[(row * m + s, 0)].to_f64()).sum();
            return sum / m as Scalar;
        }
        let p = &self.next_probs[i * self.n_actions..(i + 1) * self.n_actions];
        p.iter()
            .enumerate()
            .map(|(a, &pa)| pa * q[(row, a)].to_f64())
            .sum()
    }
}

/// A fitted FQE member with its training record.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(bound = "T: Float")]
pub struct FqeMember<T: Float = f64> {
    /// The kept Q-network (chosen by the keep rule among the checked ones).
    pub net: Network<T>,
    /// Validation TD error at every check.
    pub td_curve: Vec<Scalar>,
    /// Steps trained when it stopped.
    pub stopped_at: usize,
    /// Why it stopped.
    pub reason: StopReason,
    /// Step of the kept network's check.
    pub kept_step: usize,
    /// The step input its network reads after its other inputs, if any (docs/method.md
    /// §14.24; absent in a member written before the option existed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub steps: Option<StepInput>,
}

/// Mean `|Q(s, a) - r - gamma (1 - done) E_pi Q(s', .)|` over `data` (online net on
/// both sides), computed in `f64` from the network's outputs.
///
/// # Errors
/// If `data` is empty or the network does not fit its shapes.
pub fn td_error<T: Float>(
    net: &Network<T>,
    data: &FqeData<T>,
    gamma: Scalar,
    pred: &mut Predictor<T>,
) -> Result<Scalar> {
    Ok(td_check(net, data, gamma, pred)?.td)
}

/// One held-out check of a network: its TD error and the scale of its values there.
#[derive(Clone, Copy, Debug, PartialEq)]
struct TdCheck {
    /// [`td_error`].
    td: Scalar,
    /// Mean `|Q(s, a)|` over the same transitions.
    scale: Scalar,
}

/// [`td_error`] and the mean `|Q(s, a)|` over `data`.
fn td_check<T: Float>(
    net: &Network<T>,
    data: &FqeData<T>,
    gamma: Scalar,
    pred: &mut Predictor<T>,
) -> Result<TdCheck> {
    let n = data.len();
    if n == 0 {
        return Err(Error::input("FQE validation set", "is empty"));
    }
    let x = MatRef::from_row_major_slice(&data.x, n, data.d);
    let q: Vec<Scalar> = {
        let q = pred.predict(net, x)?;
        (0..n).map(|i| q[(i, data.actions[i])].to_f64()).collect()
    };
    let x2 = MatRef::from_row_major_slice(&data.next_x, n * data.samples, data.d);
    let q2 = pred.predict(net, x2)?;
    let total: Scalar = (0..n)
        .map(|i| (q[i] - data.rewards[i] - gamma * data.live[i] * data.expected(i, q2, i)).abs())
        .sum();
    let scale = q.iter().map(|v| v.abs()).sum::<Scalar>() / n as Scalar;
    Ok(TdCheck {
        td: total / n as Scalar,
        scale,
    })
}

/// Fits one FQE member on `train`, checking TD on `val`, from the random stream `rng`
/// (initialization and batch order). `name` labels errors.
///
/// # Errors
/// As [`fit_rules`].
pub fn fit<T: Float>(
    (train, val): (&FqeData<T>, &FqeData<T>),
    config: &Checked<FqeConfig>,
    rng: &mut Rng,
    name: &str,
) -> Result<FqeMember<T>> {
    let rule = FqeRule {
        stop: config.rule,
        keep: config.keep,
    };
    let mut members = fit_rules((train, val), config, &[rule], rng, name)?;
    // One rule in, one member out.
    Ok(members.remove(0))
}

/// One member's training state under one stopping rule and keep rule.
struct RuleTrack<T: Float> {
    rule: StoppingRule,
    keep: KeepRule,
    /// The network at the lowest TD so far, and its step (the fallback on divergence).
    lowest: Option<(Network<T>, usize)>,
    /// The keep rule's network, and its step.
    kept: Option<(Network<T>, usize)>,
    /// The lowest TD and relative TD among the checks a network may be kept from (at
    /// or after `min_steps`).
    best_td: Scalar,
    best_relative: Scalar,
    /// Checks before this step neither converge nor keep a network.
    min_steps: usize,
    stopped: Option<(StopReason, usize)>,
}

/// `slot` becomes a copy of `net` at `step` (reusing its buffer).
fn keep_copy<T: Float>(slot: &mut Option<(Network<T>, usize)>, net: &Network<T>, step: usize) {
    match slot {
        Some((b, s)) => {
            b.params_mut().copy_from(net.params());
            *s = step;
        }
        None => *slot = Some((net.clone(), step)),
    }
}

impl<T: Float> RuleTrack<T> {
    fn new(rule: FqeRule, config: &FqeConfig) -> Self {
        RuleTrack {
            rule: StoppingRule::new(
                rule.stop,
                config.tol,
                config.diverge_factor,
                config.diverge_floor,
            ),
            keep: rule.keep,
            lowest: None,
            kept: None,
            best_td: Scalar::INFINITY,
            best_relative: Scalar::INFINITY,
            min_steps: config.min_steps,
            stopped: None,
        }
    }

    /// The TD check at `step` of the network `net`: keeps `net` when it is the lowest
    /// so far or this keep rule's choice, and stops when the stopping rule says so (a
    /// diverged check's network is never kept).
    ///
    /// Before `min_steps` a check neither converges nor keeps a network: it only counts
    /// for divergence and for the lowest-TD fallback a diverged member keeps.
    fn observe(&mut self, check: TdCheck, net: &Network<T>, step: usize) {
        let early = step < self.min_steps;
        let decision = match self.rule.observe(check.td) {
            Decision::Stop(StopReason::Converged) if early => Decision::Continue,
            d => d,
        };
        if decision != Decision::Stop(StopReason::Diverged) {
            let is_lowest = self.rule.best_check() == Some(self.rule.history().len() - 1);
            if is_lowest {
                keep_copy(&mut self.lowest, net, step);
            }
            if !early && self.keeps(check) {
                keep_copy(&mut self.kept, net, step);
            }
        }
        if let Decision::Stop(r) = decision {
            self.stopped = Some((r, step));
        }
    }

    /// Whether the keep rule takes the network of `check` (one a network may be kept
    /// from), updating the lowest TD and relative TD among those checks.
    fn keeps(&mut self, check: TdCheck) -> bool {
        let relative = check.td / check.scale.max(Scalar::MIN_POSITIVE);
        let (lowest, lowest_relative) = (check.td < self.best_td, relative < self.best_relative);
        self.best_td = self.best_td.min(check.td);
        self.best_relative = self.best_relative.min(relative);
        match self.keep {
            KeepRule::LowestTd => lowest,
            KeepRule::Last => true,
            KeepRule::Within { factor } => check.td <= factor * self.best_td,
            KeepRule::RelativeTd => lowest_relative,
            KeepRule::RelativeWithin { factor } => relative <= factor * self.best_relative,
        }
    }

    /// The member this rule keeps after training stopped at `step` with `net`.
    fn member(self, net: &Network<T>, step: usize, steps: Option<StepInput>) -> FqeMember<T> {
        let (reason, stopped_at) = self.stopped.unwrap_or((StopReason::Capped, step));
        let chosen = match reason {
            StopReason::Diverged => self.lowest,
            _ => self.kept.or(self.lowest),
        };
        // No check kept a network (budget below one check interval): keep the final one.
        let (best, kept_step) = match chosen {
            Some(b) if !self.rule.history().is_empty() => b,
            _ => (net.clone(), stopped_at),
        };
        FqeMember {
            net: best,
            td_curve: self.rule.history().to_vec(),
            stopped_at,
            reason,
            kept_step,
            steps,
        }
    }
}

/// Fits one member per rule in `rules` along a single training trajectory.
///
/// The rules only decide when to stop and which checked network to keep; they never
/// change the updates or the batches drawn. So training once, until every rule has
/// stopped, gives for each rule exactly the member that [`fit`] would give with it (the
/// ablations "FQE without its stopping rule" and "FQE keeping its lowest-TD network" cost
/// only the steps past the rule's stop). `config.rule` and `config.keep` are ignored.
///
/// # Errors
/// If `train` is empty, `rules` is empty, or the training loss becomes non-finite
/// ([`Error::NonFinite`] naming `name` and the step).
pub fn fit_rules<T: Float>(
    (train, val): (&FqeData<T>, &FqeData<T>),
    config: &Checked<FqeConfig>,
    rules: &[FqeRule],
    rng: &mut Rng,
    name: &str,
) -> Result<Vec<FqeMember<T>>> {
    if train.is_empty() {
        return Err(Error::input(name, "no training transitions"));
    }
    if rules.is_empty() {
        return Err(Error::config(
            "fqe rules",
            "at least one stopping rule is needed",
        ));
    }
    let (d, n_act, b) = (train.d, train.n_actions, config.batch);
    let mut net = Network::init_in(NetSpec::fqe(d, n_act), rng)?;
    let mut target = net.clone();
    let mut trainer = Trainer::new(&net, &AdamConfig::with_lr(config.lr).check()?);
    let mut pred = Predictor::new();
    let mut tracks: Vec<RuleTrack<T>> = rules.iter().map(|&r| RuleTrack::new(r, config)).collect();
    let (mut x, mut x2) = (Mat::zeros(b, d), Mat::zeros(b * train.samples, d));
    let mut idx = vec![0usize; b];
    let mut acts = vec![0usize; b];
    let mut y = vec![T::ZERO; b];
    let mut step = 0;
    while step < config.max_steps && tracks.iter().any(|t| t.stopped.is_none()) {
        for (k, i) in idx.iter_mut().enumerate() {
            *i = rng.random_range(0..train.len());
            acts[k] = train.actions[*i];
        }
        train.rows(&train.x, &idx, &mut x);
        train.next_rows(&idx, &mut x2);
        let q2 = pred.predict(&target, x2.as_ref())?;
        for (k, &i) in idx.iter().enumerate() {
            // The target in f64 from the target net's outputs, then in the net's precision.
            y[k] = T::from_f64(
                train.rewards[i] + config.gamma * train.live[i] * train.expected(i, q2, k),
            );
        }
        trainer
            .q_step(&mut net, x.as_ref(), &acts, &y, Loss::Mse)
            .map_err(|e| Error::NonFinite {
                context: format!("{name}, step {}: {e}", step + 1),
            })?;
        step += 1;
        if step % config.target_every == 0 {
            target.params_mut().copy_from(net.params());
        }
        if step % config.check_every == 0 {
            let check = td_check(&net, val, config.gamma, &mut pred)?;
            for t in tracks.iter_mut().filter(|t| t.stopped.is_none()) {
                t.observe(check, &net, step);
            }
        }
    }
    Ok(tracks
        .into_iter()
        .map(|t| t.member(&net, step, train.steps))
        .collect())
}

/// `samples` draws of a continuous `policy`'s action at each next state of `data`:
/// transition `i`'s draw `j` is row `i * samples + j`, drawn from the stream
/// `(streams.seed, "<streams.label>/<row>")`, so the draws depend only on the seed,
/// never on batching or threads.
///
/// # Errors
/// If the policy fails or its width is not the data's.
pub fn next_action_draws(
    data: &crate::data::ContinuousDataset,
    policy: &dyn crate::policy::ContinuousPolicy,
    samples: usize,
    streams: crate::seed::Streams<'_>,
) -> Result<crate::states::States> {
    let (d, k) = (data.state_dim(), data.action_dim());
    if policy.action_dim() != k {
        return Err(Error::shape(
            "policy action dimensions",
            k,
            policy.action_dim(),
        ));
    }
    let state = |i| data.next_state(i);
    crate::policy::draw_actions(policy, (data.len(), d), state, samples, |r| streams.item(r))
}
