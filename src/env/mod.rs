//! The paper's two benchmark environments (SPEC 2) behind one trait.
//!
//! Environments are stateless dynamics: [`Environment::step`] maps any state and action to
//! the next state, reward and termination flag, so ground-truth rollouts can start
//! mid-episode and model-predicted states can be tested for termination. Every state
//! includes the time step `t` (SPEC 1), so the time limit keeps the MDP Markov; the last
//! step of an episode, at the goal or at the horizon, is terminal.

use serde::{Deserialize, Serialize};

use crate::nn::FeatureScaler;
use crate::seed::Rng;
use crate::{Error, Result, Scalar};

pub mod mountain_car;
pub mod two_d_world;

pub use mountain_car::MountainCar;
pub use two_d_world::TwoDWorld;

/// The dynamics, rewards and declared bounds of an episodic environment.
pub trait Environment: Send + Sync + std::fmt::Debug {
    /// The environment's name, used in random-stream labels and messages (for the
    /// paper's environments, [`EnvId::name`]).
    fn name(&self) -> &str;
    /// Width of a state, the time step included.
    fn state_dim(&self) -> usize;
    /// Number of discrete actions.
    fn n_actions(&self) -> usize;
    /// Declared per-feature lower bounds (used for input scaling and clamping).
    fn lower(&self) -> &[Scalar];
    /// Declared per-feature upper bounds.
    fn upper(&self) -> &[Scalar];
    /// Maximum number of steps in an episode.
    fn horizon(&self) -> usize;
    /// Index of the time-step feature.
    fn time_feature(&self) -> usize;
    /// Writes a fresh initial state into `out`.
    fn reset(&self, rng: &mut Rng, out: &mut [Scalar]);
    /// Applies `action` in `state`, writes the next state into `next` and returns the
    /// reward and whether the next state is terminal.
    fn step(&self, state: &[Scalar], action: usize, next: &mut [Scalar]) -> (Scalar, bool);
    /// Whether a state is terminal: the goal, or the horizon reached. Works on any state,
    /// including a model's predictions.
    fn is_terminal(&self, state: &[Scalar]) -> bool;

    /// The fixed map of every feature from its declared bounds onto `[-1, 1]` (SPEC 1).
    fn scaler(&self) -> FeatureScaler {
        // The bounds are compile-time constants with lo < hi (checked by a test).
        FeatureScaler::new(self.lower().to_vec(), self.upper().to_vec())
            .expect("declared bounds are valid")
    }
}

/// The environments of the paper.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum EnvId {
    /// The 2DWorld navigation task (SPEC 2.1).
    #[serde(rename = "2dworld")]
    TwoDWorld,
    /// Gymnasium's Mountain Car with a 300-step horizon (SPEC 2.2).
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
