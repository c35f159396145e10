//! The two traits every task implements: [`Task`], what is known without the dynamics,
//! and [`Environment`], a task that can also be simulated.

use super::action_space::ActionSpace;
use crate::scaling::FeatureScaler;
use crate::seed::Rng;
use crate::{Result, Scalar};

/// What is known of an episodic task without its dynamics: dimensions, declared bounds,
/// horizon, which feature (if any) is the time step, and the termination rule. This is
/// all a learned model's rollouts (docs/method.md §7) and FQE need; a user's own task (a
/// `UserTask` read from a spec file) has only this.
pub trait Task: Send + Sync + std::fmt::Debug {
    /// The task's name, used in random-stream labels and messages (for the paper's
    /// environments, `EnvId::name`).
    fn name(&self) -> &str;
    /// Width of a state, the time step (if any) included.
    fn state_dim(&self) -> usize;
    /// The task's actions: discrete choices or a box.
    fn action_space(&self) -> &ActionSpace;
    /// Number of discrete actions; 0 for a box action space (which has no such count:
    /// see [`action_space`](Self::action_space)).
    fn n_actions(&self) -> usize {
        self.action_space().n_discrete().unwrap_or(0)
    }
    /// Width of an action's encoding as a model input ([`ActionSpace::width`]).
    fn action_width(&self) -> usize {
        self.action_space().width()
    }
    /// Declared per-feature lower bounds (used for input scaling and clamping).
    fn lower(&self) -> &[Scalar];
    /// Declared per-feature upper bounds.
    fn upper(&self) -> &[Scalar];
    /// Maximum number of steps in an episode (model rollouts never run longer).
    fn horizon(&self) -> usize;
    /// Index of the time-step feature, if the state has one: it advances by exactly 1 per
    /// step and is not learned.
    fn time_feature(&self) -> Option<usize>;
    /// Whether the task's declared rule ends an episode in this state before the horizon:
    /// a goal (for a user's task also a termination region, see
    /// [`TaskSpec`](super::TaskSpec)). Works on any state, including a model's predictions.
    fn is_goal(&self, state: &[Scalar]) -> bool;

    /// Whether a state is terminal: a goal, or the horizon reached by the time feature.
    fn is_terminal(&self, state: &[Scalar]) -> bool {
        self.is_goal(state) || self.is_time_up(state)
    }

    /// Whether the state's time feature has reached the horizon (never, without one).
    fn is_time_up(&self, state: &[Scalar]) -> bool {
        self.time_feature()
            .is_some_and(|t| state[t] >= self.horizon() as Scalar)
    }

    /// The fixed map of every feature from its declared bounds onto `[-1, 1]`
    /// (`docs/method.md` §1). Errors when the bounds are not finite with `lower < upper`
    /// for every feature, or differ in length.
    fn scaler(&self) -> Result<FeatureScaler> {
        FeatureScaler::new(self.lower().to_vec(), self.upper().to_vec())
    }
}

/// A task with its true dynamics: fresh initial states and steps, so episodes can be
/// simulated (logged data, ground truth, DQN training).
pub trait Environment: Task {
    /// Writes a fresh initial state into `out`.
    fn reset(&self, rng: &mut Rng, out: &mut [Scalar]);
    /// Applies `action` in `state`, writes the next state into `next` and returns the
    /// reward and whether the next state is terminal.
    fn step(&self, state: &[Scalar], action: usize, next: &mut [Scalar]) -> (Scalar, bool);
}

/// A task with continuous (box) actions and its true dynamics, as [`Environment`] is
/// for discrete ones.
pub trait ContinuousEnvironment: Task {
    /// Writes a fresh initial state into `out`.
    fn reset(&self, rng: &mut Rng, out: &mut [Scalar]);
    /// Applies `action` (one value per action dimension) in `state`, writes the next
    /// state into `next` and returns the reward and whether the next state is terminal.
    fn step(&self, state: &[Scalar], action: &[Scalar], next: &mut [Scalar]) -> (Scalar, bool);
}
