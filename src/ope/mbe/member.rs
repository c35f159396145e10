//! A model-based member: a transition model and a reward model, fitted from their own
//! random streams so that members of the two reward models share their transition nets.

use rand::RngExt;
use serde::{Deserialize, Serialize};

use super::config::{MbeConfig, RewardModel};
use super::reward::{RewardNets, fit_reward, reward_split};
use super::termination::{LearnedTermination, RolloutEnds, Termination, fit_termination};
use super::transition::{TransitionModel, fit_transition};
use crate::checked::Checked;
use crate::data::{ActionColumn, Dataset};
use crate::env::Task;
use crate::nn::Float;
use crate::seed::{Rng, stream};
use crate::{Error, Result, Scalar};

/// A fitted model-based member.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(bound = "T: Float")]
pub struct MbeMember<T: Float = f64> {
    /// Predicts the next state.
    pub transition: TransitionModel<T>,
    /// Predicts rewards.
    pub reward: RewardNets<T>,
    /// The largest reward of a training transition that does not enter the goal: a
    /// larger predicted reward on a step that does not end the rollout is a bonus
    /// without termination (a diagnostic of reward extrapolation).
    pub step_reward_max: Scalar,
    /// How its rollouts end besides the horizon (left out of saved members when it is the
    /// task's declared rule).
    #[serde(default, skip_serializing_if = "RolloutEnds::is_declared")]
    pub ends: RolloutEnds<T>,
}

/// A member's random streams: one seed drawn from the member's own stream, then one
/// stream per model, `"transition"` and `"reward/<model>"` under it. The transition
/// stream does not depend on the reward model, so both reward models' members share
/// their transition nets.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ModelStreams {
    seed: u64,
}

impl ModelStreams {
    /// The streams of the member whose own stream is `rng` (one draw).
    pub fn draw(rng: &mut Rng) -> Self {
        ModelStreams { seed: rng.random() }
    }

    /// The transition net's stream.
    pub fn transition(&self) -> Rng {
        stream(self.seed, "transition")
    }

    /// The reward model's stream.
    pub fn reward(&self, model: RewardModel) -> Rng {
        stream(self.seed, &format!("reward/{model}"))
    }

    /// The learned termination classifier's stream.
    pub fn termination(&self) -> Rng {
        stream(self.seed, "termination")
    }
}

/// Errors unless `train` and `val` can fit a member of `task`.
fn check_data<A: ActionColumn>(
    train: &Dataset<A>,
    val: &Dataset<A>,
    task: &dyn Task,
    name: &str,
) -> Result<()> {
    if train.is_empty() || val.is_empty() {
        return Err(Error::input(
            name,
            "needs training and validation transitions",
        ));
    }
    if train.state_dim() != task.state_dim() {
        return Err(Error::shape(
            format!("{name}: data states"),
            task.state_dim(),
            train.state_dim(),
        ));
    }
    Ok(())
}

/// What one model-based member's models are fitted from (`A`: the data's actions,
/// indices by default).
pub struct MemberFit<'a, A = Vec<usize>> {
    /// Training transitions.
    pub train: &'a Dataset<A>,
    /// Validation transitions (early stopping).
    pub val: &'a Dataset<A>,
    /// What is known of the task (bounds, time feature, termination rule).
    pub task: &'a dyn Task,
    /// The checked model-based configuration.
    pub config: &'a Checked<MbeConfig>,
    /// The member's streams.
    pub streams: ModelStreams,
    /// The member's identity, for errors.
    pub name: &'a str,
}

impl<A> Clone for MemberFit<'_, A> {
    fn clone(&self) -> Self {
        *self
    }
}

impl<A> Copy for MemberFit<'_, A> {}

impl<A: ActionColumn> std::fmt::Debug for MemberFit<'_, A> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MemberFit")
            .field("train", &self.train.len())
            .field("val", &self.val.len())
            .field("config", self.config)
            .field("streams", &self.streams)
            .field("name", &self.name)
            .finish_non_exhaustive()
    }
}

/// Fits one member's transition model (see [`ModelStreams`]).
///
/// # Errors
/// If the data cannot fit a member of the task, or training fails.
pub fn fit_member_transition<T: Float, A: ActionColumn>(
    fit: &MemberFit<'_, A>,
) -> Result<TransitionModel<T>> {
    check_data(fit.train, fit.val, fit.task, fit.name)?;
    fit_transition(
        (fit.train, fit.val),
        fit.task,
        fit.config,
        &mut fit.streams.transition(),
        fit.name,
    )
}

/// Fits one member's reward model `model` (see [`ModelStreams`]).
///
/// # Errors
/// If the data cannot fit a member of the task, or training fails.
pub fn fit_member_reward<T: Float, A: ActionColumn>(
    fit: &MemberFit<'_, A>,
    model: RewardModel,
) -> Result<RewardNets<T>> {
    check_data(fit.train, fit.val, fit.task, fit.name)?;
    fit_reward(
        (fit.train, fit.val),
        fit.task,
        fit.config,
        model,
        &mut fit.streams.reward(model),
        fit.name,
    )
}

/// Fits one member's termination classifier (see [`ModelStreams`]) for
/// [`Termination::Learned`].
///
/// # Errors
/// If the data cannot fit a member of the task, or training fails.
pub fn fit_member_termination<T: Float, A: ActionColumn>(
    fit: &MemberFit<'_, A>,
) -> Result<LearnedTermination<T>> {
    check_data(fit.train, fit.val, fit.task, fit.name)?;
    fit_termination(
        (fit.train, fit.val),
        fit.task,
        fit.config,
        &mut fit.streams.termination(),
        fit.name,
    )
}

impl<T: Float> MbeMember<T> {
    /// A member ending its rollouts by the task's declared rule, from its two fitted
    /// models and the data they were fitted on.
    pub fn new<A: ActionColumn>(
        transition: TransitionModel<T>,
        reward: RewardNets<T>,
        train: &Dataset<A>,
        task: &dyn Task,
    ) -> Self {
        MbeMember {
            transition,
            reward,
            step_reward_max: Scalar::NEG_INFINITY,
            ends: RolloutEnds::Declared,
        }
        .with_ends(RolloutEnds::Declared, train, task)
    }

    /// The member with its rollouts ended by `ends` (the largest step reward recomputed
    /// from `train`'s steps that do not end an episode under that rule).
    pub fn with_ends<A: ActionColumn>(
        mut self,
        ends: RolloutEnds<T>,
        train: &Dataset<A>,
        task: &dyn Task,
    ) -> Self {
        let (steps, _) = reward_split(train, task, ends.kind());
        self.step_reward_max = steps
            .rewards
            .iter()
            .copied()
            .fold(Scalar::NEG_INFINITY, Scalar::max);
        self.ends = ends;
        self
    }
}

impl<T: Float> MbeMember<T> {
    /// The member's one-step predictions at every logged `(state, action)` of `data`:
    /// the next state and the reward (the state-action reward, or for a
    /// termination-aware model the step reward), e.g. to measure the models' error on
    /// held-out transitions.
    ///
    /// # Errors
    /// If the data's width or actions do not fit the task, or its bounds are invalid.
    pub fn one_step<A: ActionColumn>(
        &self,
        task: &dyn Task,
        data: &Dataset<A>,
    ) -> Result<(crate::states::States, Vec<Scalar>)> {
        let scaler = task.scaler()?;
        let inputs =
            super::nets::model_data(data, &scaler, task.action_space(), task.time_feature());
        let x = crate::nn::cast_mat::<T>(inputs.x.as_ref());
        let mut pred = crate::nn::Predictor::new();
        let mut next = crate::states::States::zeros(task.state_dim(), data.len());
        self.transition.next_states(
            task,
            &scaler,
            (x.as_ref(), &data.states),
            &mut pred,
            &mut next,
        )?;
        let mut rewards = vec![0.0; data.len()];
        let ends = vec![false; data.len()];
        let mut scratch = super::reward::RewardScratch::default();
        self.reward
            .step_rewards((x.as_ref(), &ends), &mut pred, &mut scratch, &mut rewards)?;
        Ok((next, rewards))
    }
}

/// Fits one member: its transition model, its `config.reward_model` and, for a learned
/// termination, its classifier.
///
/// # Errors
/// As [`fit_member_transition`], [`fit_member_reward`] and [`fit_member_termination`].
pub fn fit<T: Float, A: ActionColumn>(fit: &MemberFit<'_, A>) -> Result<MbeMember<T>> {
    let transition = fit_member_transition(fit)?;
    let reward = fit_member_reward(fit, fit.config.reward_model)?;
    let ends = match fit.config.termination {
        Termination::Declared => RolloutEnds::Declared,
        Termination::Learned => RolloutEnds::Learned(fit_member_termination(fit)?),
        Termination::None => RolloutEnds::Horizon,
    };
    Ok(
        MbeMember::new(transition, reward, fit.train, fit.task)
            .with_ends(ends, fit.train, fit.task),
    )
}
