//! Reward models (docs/method.md §7).
//!
//! - [`RewardNets::StateAction`], the paper's literal model: one net of `(s, a)` for every
//!   step, clamped to the training data's reward range.
//! - [`RewardNets::TerminationAware`]: the termination rule splits the logged transitions
//!   into goal entries (`done` with a next state the task's known rule calls a goal, not
//!   an episode cut by the horizon; under a learned rule the logged terminations, see
//!   [`super::termination`]) and every other step. A step net learns the others and
//!   is clamped to their reward range; the goal entries get a goal net (clamped to theirs)
//!   when there are at least a minibatch of them for training and one for validation,
//!   else their mean reward. Any part whose rewards are all equal is that value, with no
//!   net (a net clamped to a one-point range could return nothing else). In a rollout the
//!   goal reward is paid only on a step the rule ends (a predicted goal, or a learned
//!   rule's draw), and the step net's everywhere else, so a goal bonus
//!   is earned once, on entering the goal, and never extrapolated to steps that do not
//!   end there. Without goal entries in the data (a task without a goal) the step net
//!   pays every step.

use faer::MatRef;
use serde::{Deserialize, Serialize};

use super::config::{MbeConfig, RewardModel};
use super::nets::{NetRecord, fit_net, model_data};
use super::termination::{Termination, ends_episode};
use crate::data::{ActionColumn, Dataset};
use crate::env::Task;
use crate::nn::{Float, NetSpec, Network, Predictor};
use crate::seed::Rng;
use crate::{Error, Result, Scalar};

/// One fitted reward net with the range its predictions are clamped to.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(bound = "T: Float")]
pub struct RewardNet<T: Float = f64> {
    /// Predicts the reward of `(s, a)`.
    pub net: Network<T>,
    /// Smallest reward of the transitions it learned.
    pub min: Scalar,
    /// Largest reward of the transitions it learned.
    pub max: Scalar,
    /// Its training record.
    pub record: NetRecord,
}

/// The reward model of one kind of step: a net, or a fixed value.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", bound = "T: Float")]
pub enum RewardFit<T: Float = f64> {
    /// A net trained on the transitions, clamped to their reward range.
    Net(RewardNet<T>),
    /// The mean reward of the transitions: exact when they all pay the same (a net
    /// clamped to that one-point range could return nothing else), a stand-in when there
    /// are too few to train and validate a net.
    Fixed {
        /// The mean reward.
        value: Scalar,
        /// Transitions it summarizes.
        count: usize,
    },
}

/// A member's fitted reward model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", bound = "T: Float")]
pub enum RewardNets<T: Float = f64> {
    /// One model of `(s, a)` for every step.
    StateAction(RewardFit<T>),
    /// A step model, and a goal model when the data hold goal entries.
    TerminationAware {
        /// Pays every step that does not enter the goal.
        step: RewardFit<T>,
        /// Pays steps into the goal (`None`: the data hold none; the step model pays).
        goal: Option<RewardFit<T>>,
    },
}

/// Reusable buffers for the goal rows of a rollout step.
#[derive(Debug)]
pub(super) struct RewardScratch<T> {
    goal_rows: Vec<usize>,
    goal_x: Vec<T>,
}

impl<T> Default for RewardScratch<T> {
    fn default() -> Self {
        RewardScratch {
            goal_rows: Vec::new(),
            goal_x: Vec::new(),
        }
    }
}

/// Splits transitions into (every other step, episode ends) under the termination
/// `rule` ([`ends_episode`]): for the declared rule an end is terminal with a next state
/// the task's rule calls a goal, for a learned rule a logged termination; steps cut by
/// the horizon are never ends.
pub fn reward_split<A: ActionColumn>(
    data: &Dataset<A>,
    task: &dyn Task,
    rule: Termination,
) -> (Dataset<A>, Dataset<A>) {
    let (mut steps, mut goals) = (data.empty_like(), data.empty_like());
    for i in 0..data.len() {
        if ends_episode(&data.step(i), task, rule) {
            goals.push_copy(data, i);
        } else {
            steps.push_copy(data, i);
        }
    }
    (steps, goals)
}

/// The smallest and largest reward of `data` (`(inf, -inf)` when empty).
fn reward_range<A: ActionColumn>(data: &Dataset<A>) -> (Scalar, Scalar) {
    data.rewards
        .iter()
        .fold((Scalar::INFINITY, Scalar::NEG_INFINITY), |(lo, hi), &r| {
            (lo.min(r), hi.max(r))
        })
}

/// Fits the reward model of `train`'s transitions, validating on `val`'s: the fixed
/// mean when every reward is the same or there are too few transitions to train (a
/// minibatch) and validate (one) a net, else a net.
fn fit_reward_fit<T: Float, A: ActionColumn>(
    (train, val): (&Dataset<A>, &Dataset<A>),
    task: &dyn Task,
    config: &MbeConfig,
    rng: &mut Rng,
    name: &str,
) -> Result<RewardFit<T>> {
    let (min, max) = reward_range(train);
    if min == max || train.len() < config.batch || val.is_empty() {
        return Ok(RewardFit::Fixed {
            value: train.rewards.iter().sum::<Scalar>() / train.len().max(1) as Scalar,
            count: train.len(),
        });
    }
    let (d, n_act, time) = (task.state_dim(), task.action_width(), task.time_feature());
    let scaler = task.scaler()?;
    let tr = model_data(train, &scaler, task.action_space(), time);
    let va = model_data(val, &scaler, task.action_space(), time);
    let (net, record) = fit_net(
        NetSpec::mbe(d + n_act, 1),
        (&tr.x, &tr.reward),
        (&va.x, &va.reward),
        config,
        rng,
        name,
    )?;
    Ok(RewardFit::Net(RewardNet {
        net,
        min,
        max,
        record,
    }))
}

/// Fits the reward model `model` on `train`, validating on `val`, from the stream `rng`.
///
/// # Errors
/// If the termination-aware model has no step transitions to learn from, or training
/// fails.
pub fn fit_reward<T: Float, A: ActionColumn>(
    (train, val): (&Dataset<A>, &Dataset<A>),
    task: &dyn Task,
    config: &MbeConfig,
    model: RewardModel,
    rng: &mut Rng,
    name: &str,
) -> Result<RewardNets<T>> {
    match model {
        RewardModel::StateAction => Ok(RewardNets::StateAction(fit_reward_fit(
            (train, val),
            task,
            config,
            rng,
            &format!("{name}/reward"),
        )?)),
        RewardModel::TerminationAware => {
            let (step_tr, goal_tr) = reward_split(train, task, config.termination);
            let (step_va, goal_va) = reward_split(val, task, config.termination);
            if step_tr.is_empty() {
                return Err(Error::input(
                    name,
                    "every logged transition enters the goal: the step reward model has \
                     nothing to learn (use the state_action reward model)",
                ));
            }
            let step = fit_reward_fit(
                (&step_tr, &step_va),
                task,
                config,
                rng,
                &format!("{name}/reward-step"),
            )?;
            let goal = if goal_tr.is_empty() {
                None
            } else {
                Some(fit_reward_fit(
                    (&goal_tr, &goal_va),
                    task,
                    config,
                    rng,
                    &format!("{name}/reward-goal"),
                )?)
            };
            Ok(RewardNets::TerminationAware { step, goal })
        }
    }
}

impl<T: Float> RewardFit<T> {
    /// The rewards of the rows of `x` into `out` (a net's clamped to its range); returns
    /// how many were clamped among the rows not in `skip` (sorted; rows another model
    /// pays).
    fn rewards(
        &self,
        x: MatRef<'_, T>,
        pred: &mut Predictor<T>,
        out: &mut [Scalar],
        skip: &[usize],
    ) -> Result<usize> {
        let net = match self {
            RewardFit::Fixed { value, .. } => {
                out[..x.nrows()].fill(*value);
                return Ok(0);
            }
            RewardFit::Net(net) => net,
        };
        let r = pred.predict(&net.net, x)?;
        let (mut n, mut next_skip) = (0, skip.iter().peekable());
        for (i, o) in out.iter_mut().enumerate().take(x.nrows()) {
            let raw = r[(i, 0)].to_f64();
            *o = raw.clamp(net.min, net.max);
            if next_skip.next_if(|&&k| k == i).is_none() {
                n += usize::from(*o != raw);
            }
        }
        Ok(n)
    }

    /// The fixed value, if this model is one.
    fn fixed(&self) -> Option<Scalar> {
        match self {
            RewardFit::Fixed { value, .. } => Some(*value),
            RewardFit::Net(_) => None,
        }
    }
}

impl<T: Float> RewardNets<T> {
    /// The one reward every step is paid, if the model is that simple (all its parts are
    /// the same fixed value): two members with the same transition model and the same
    /// such value predict the same.
    pub fn constant(&self) -> Option<Scalar> {
        match self {
            RewardNets::StateAction(f) => f.fixed(),
            RewardNets::TerminationAware { step, goal } => {
                let v = step.fixed()?;
                match goal {
                    None => Some(v),
                    Some(g) => (g.fixed()? == v).then_some(v),
                }
            }
        }
    }

    /// The rewards of one model step for the rows of `x` (their model inputs), given
    /// which of them end their rollout by termination (`ends`), into `out`. Returns how
    /// many were clamped.
    pub(super) fn step_rewards(
        &self,
        (x, ends): (MatRef<'_, T>, &[bool]),
        pred: &mut Predictor<T>,
        scratch: &mut RewardScratch<T>,
        out: &mut [Scalar],
    ) -> Result<usize> {
        let (step, goal) = match self {
            RewardNets::StateAction(f) => return f.rewards(x, pred, out, &[]),
            RewardNets::TerminationAware { step, goal } => (step, goal),
        };
        let m = x.nrows();
        scratch.goal_rows.clear();
        if goal.is_some() {
            scratch.goal_rows.extend((0..m).filter(|&i| ends[i]));
        }
        // The step model pays every row; goal rows are then overwritten (and their step
        // rewards not counted as clamped).
        let mut n = step.rewards(x, pred, out, &scratch.goal_rows)?;
        match goal {
            Some(RewardFit::Fixed { value, .. }) => {
                for &i in &scratch.goal_rows {
                    out[i] = *value;
                }
            }
            Some(RewardFit::Net(net)) if !scratch.goal_rows.is_empty() => {
                n += goal_rewards(net, x, scratch, pred, out)?;
            }
            _ => {}
        }
        Ok(n)
    }
}

/// The goal net's rewards for the goal rows of `scratch`, into `out`; returns how many
/// were clamped.
fn goal_rewards<T: Float>(
    net: &RewardNet<T>,
    x: MatRef<'_, T>,
    scratch: &mut RewardScratch<T>,
    pred: &mut Predictor<T>,
    out: &mut [Scalar],
) -> Result<usize> {
    let (g, w) = (scratch.goal_rows.len(), x.ncols());
    scratch.goal_x.resize(g * w, T::ZERO);
    for (r, &i) in scratch.goal_rows.iter().enumerate() {
        for j in 0..w {
            scratch.goal_x[j * g + r] = x[(i, j)];
        }
    }
    let gx = MatRef::from_column_major_slice(&scratch.goal_x, g, w);
    let rewards = pred.predict(&net.net, gx)?;
    let mut n = 0;
    for (r, &i) in scratch.goal_rows.iter().enumerate() {
        let raw = rewards[(r, 0)].to_f64();
        out[i] = raw.clamp(net.min, net.max);
        n += usize::from(out[i] != raw);
    }
    Ok(n)
}
