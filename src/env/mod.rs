//! The paper's two benchmark environments (docs/method.md §2) and users' own tasks, behind two
//! traits: [`Task`] (what is known without the dynamics) and [`Environment`] (a task
//! that can also be simulated).
//!
//! Environments are stateless dynamics: [`Environment::step`] maps any state and action to
//! the next state, reward and termination flag, so ground-truth rollouts can start
//! mid-episode and model-predicted states can be tested for termination. Every state
//! includes the time step `t` (docs/method.md §1), so the time limit keeps the MDP
//! Markov; the last step of an episode, at the goal or at the horizon, is terminal.

pub mod action_space;
pub mod id;
pub mod mountain_car;
pub mod pendulum;
pub mod task;
pub mod two_d_world;
pub mod user;

pub use action_space::{ActionBox, ActionSpace};
pub use id::EnvId;
pub use mountain_car::MountainCar;
pub use pendulum::Pendulum;
pub use task::{ContinuousEnvironment, Environment, Task};
pub use two_d_world::TwoDWorld;
pub use user::{GoalBox, TaskSpec, UserTask};
