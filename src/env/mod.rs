//! The paper's two benchmark environments (docs/method.md §2) and users' own tasks, behind two
//! traits: [`Task`] (what is known without the dynamics) and [`Environment`] (a task
//! that can also be simulated).
//!
//! Environments are stateless dynamics: [`Environment::step`] maps any state and action to
//! the next state, reward and termination flag, so ground-truth rollouts can start
//! mid-episode and model-predicted states can be tested for termination. Every state
//! includes the time step `t` (docs/method.md §1), so the time limit keeps the MDP
//! Markov; the last step of an episode, at the goal or at the horizon, is terminal.

use serde::{Deserialize, Serialize};

use crate::scaling::FeatureScaler;
use crate::seed::Rng;
use crate::{Error, Result, Scalar};

pub mod mountain_car;
pub mod two_d_world;
pub mod user;

pub use mountain_car::MountainCar;
pub use two_d_world::TwoDWorld;
pub use user::{GoalBox, TaskSpec, UserTask};

/// What is known of an episodic task without its dynamics: dimensions, declared bounds,
/// horizon, which feature (if any) is the time step, and the termination rule. This is
/// all a learned model's rollouts (docs/method.md §7) and FQE need; a user's own task (a
/// [`UserTask`] read from a spec file) has only this.
pub trait Task: Send + Sync + std::fmt::Debug {
    /// The task's name, used in random-stream labels and messages (for the paper's
    /// environments, [`EnvId::name`]).
    fn name(&self) -> &str;
    /// Width of a state, the time step (if any) included.
    fn state_dim(&self) -> usize;
    /// Number of discrete actions.
    fn n_actions(&self) -> usize;
    /// Declared per-feature lower bounds (used for input scaling and clamping).
    fn lower(&self) -> &[Scalar];
    /// Declared per-feature upper bounds.
    fn upper(&self) -> &[Scalar];
    /// Maximum number of steps in an episode (model rollouts never run longer).
    fn horizon(&self) -> usize;
    /// Index of the time-step feature, if the state has one: it advances by exactly 1 per
    /// step and is not learned.
    fn time_feature(&self) -> Option<usize>;
    /// Whether a state is terminal: the goal, or the horizon reached. Works on any state,
    /// including a model's predictions.
    fn is_terminal(&self, state: &[Scalar]) -> bool;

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

/// The environments of the paper.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum EnvId {
    /// The 2DWorld navigation task (docs/method.md §2.1).
    #[serde(rename = "2dworld")]
    TwoDWorld,
    /// Gymnasium's Mountain Car with a 300-step horizon (docs/method.md §2.2).
    #[serde(rename = "mountaincar")]
    MountainCar,
}

static TWO_D_WORLD: TwoDWorld = TwoDWorld::new();
static MOUNTAIN_CAR: MountainCar = MountainCar::new();

impl EnvId {
    /// Both environments.
    pub const ALL: [EnvId; 2] = [EnvId::TwoDWorld, EnvId::MountainCar];

    /// The environment's dynamics.
    pub fn env(self) -> &'static dyn Environment {
        match self {
            EnvId::TwoDWorld => &TWO_D_WORLD,
            EnvId::MountainCar => &MOUNTAIN_CAR,
        }
    }

    /// The name used on the command line and in file paths.
    pub fn name(self) -> &'static str {
        match self {
            EnvId::TwoDWorld => "2dworld",
            EnvId::MountainCar => "mountaincar",
        }
    }

    /// Parses [`name`](Self::name).
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "2dworld" => Ok(EnvId::TwoDWorld),
            "mountaincar" => Ok(EnvId::MountainCar),
            other => Err(Error::config(
                "env",
                format!("unknown environment {other:?} (expected 2dworld or mountaincar)"),
            )),
        }
    }
}

impl std::fmt::Display for EnvId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}
