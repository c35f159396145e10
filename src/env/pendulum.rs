//! Pendulum: Gymnasium's `Pendulum-v1` dynamics exactly, a continuous-action task (one
//! torque in `[-2, 2]`) with a dense cost, no termination and a 200-step cut, the time
//! step in the state.
//!
//! The state is Gymnasium's observation `(cos theta, sin theta, theta_dot)` in `f64`,
//! followed by the time step `t`: the angle itself enters the dynamics only through its
//! sine and its value modulo `2 pi`, so the observation is Markov and a model can learn
//! from it. Torques outside `[-2, 2]` are clipped as in Gymnasium.
//!
//! ```
//! use ssw::env::{ContinuousEnvironment, Pendulum, Task};
//! let env = Pendulum::new();
//! let mut next = [0.0; 4];
//! // Hanging straight down at rest, no torque: it stays, at the largest angle cost.
//! let (reward, done) = env.step(&[-1.0, 0.0, 0.0, 0.0], &[0.0], &mut next);
//! assert!((reward + std::f64::consts::PI.powi(2)).abs() < 1e-12);
//! assert!(!done && next[3] == 1.0);
//! assert_eq!(env.action_width(), 1);
//! ```

use rand::RngExt;

use super::action_space::{ActionBox, ActionSpace};
use super::task::{ContinuousEnvironment, Task};
use crate::Scalar;
use crate::seed::Rng;

/// The task's name in messages and random-stream labels.
pub const NAME: &str = "pendulum";
/// Largest torque magnitude.
pub const MAX_TORQUE: Scalar = 2.0;
/// Largest angular speed magnitude.
pub const MAX_SPEED: Scalar = 8.0;
/// Time per step.
pub const DT: Scalar = 0.05;
/// Gymnasium's default gravity.
pub const GRAVITY: Scalar = 10.0;
/// Steps per episode (Gymnasium's `TimeLimit` for `Pendulum-v1`).
pub const HORIZON: usize = 200;

const LOWER: [Scalar; 4] = [-1.0, -1.0, -MAX_SPEED, 0.0];
const UPPER: [Scalar; 4] = [1.0, 1.0, MAX_SPEED, HORIZON as Scalar];

/// Gymnasium's `angle_normalize`: `((x + pi) mod 2 pi) - pi`, Python's modulo (the
/// divisor's sign).
pub fn angle_normalize(x: Scalar) -> Scalar {
    use std::f64::consts::PI;
    (x + PI).rem_euclid(2.0 * PI) - PI
}

/// Pendulum-v1 (see the [module documentation](self)).
#[derive(Clone, Debug)]
pub struct Pendulum {
    actions: ActionSpace,
}

impl Default for Pendulum {
    fn default() -> Self {
        Self::new()
    }
}

impl Pendulum {
    /// The task with Gymnasium's defaults (gravity 10, unit mass and length).
    pub fn new() -> Self {
        Pendulum {
            // Finite bounds with low < high: the box cannot be refused.
            actions: ActionSpace::Box(
                ActionBox::new(vec![-MAX_TORQUE], vec![MAX_TORQUE])
                    .expect("[-2, 2] is a valid box"),
            ),
        }
    }

    /// Gymnasium's step on the internal state `(theta, theta_dot)` with torque `u`, in
    /// its operation order: the next `(theta, theta_dot)` and the reward.
    pub fn physics(theta: Scalar, theta_dot: Scalar, u: Scalar) -> (Scalar, Scalar, Scalar) {
        let u = u.clamp(-MAX_TORQUE, MAX_TORQUE);
        let costs = angle_normalize(theta).powi(2) + 0.1 * theta_dot.powi(2) + 0.001 * (u * u);
        // `3 * g / (2 * l)` and `3 / (m * l^2)` with m = l = 1.
        let coef = 3.0 * GRAVITY / 2.0;
        let new_dot =
            (theta_dot + (coef * theta.sin() + 3.0 * u) * DT).clamp(-MAX_SPEED, MAX_SPEED);
        (theta + new_dot * DT, new_dot, -costs)
    }
}

impl Task for Pendulum {
    fn name(&self) -> &str {
        NAME
    }
    fn state_dim(&self) -> usize {
        4
    }
    fn action_space(&self) -> &ActionSpace {
        &self.actions
    }
    fn lower(&self) -> &[Scalar] {
        &LOWER
    }
    fn upper(&self) -> &[Scalar] {
        &UPPER
    }
    fn horizon(&self) -> usize {
        HORIZON
    }
    fn time_feature(&self) -> Option<usize> {
        Some(3)
    }
    fn is_goal(&self, _: &[Scalar]) -> bool {
        false
    }
}

impl ContinuousEnvironment for Pendulum {
    fn reset(&self, rng: &mut Rng, out: &mut [Scalar]) {
        let theta: Scalar = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
        out[0] = theta.cos();
        out[1] = theta.sin();
        out[2] = rng.random_range(-1.0..1.0);
        out[3] = 0.0;
    }

    fn step(&self, s: &[Scalar], action: &[Scalar], next: &mut [Scalar]) -> (Scalar, bool) {
        let theta = s[1].atan2(s[0]);
        let (theta, theta_dot, reward) = Self::physics(theta, s[2], action[0]);
        next[0] = theta.cos();
        next[1] = theta.sin();
        next[2] = theta_dot;
        next[3] = s[3] + 1.0;
        (reward, self.is_terminal(next))
    }
}
