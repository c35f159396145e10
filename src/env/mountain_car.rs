//! Mountain Car (docs/method.md §2.2): Gymnasium's `MountainCar-v0` dynamics exactly, with a
//! 300-step horizon and the time step in the state.

use rand::RngExt;

use super::action_space::ActionSpace;
use super::task::{Environment, Task};
use crate::Scalar;
use crate::seed::Rng;

/// The environment's actions.
static ACTIONS: ActionSpace = ActionSpace::Discrete(3);

/// The environment's name on the command line and in file paths.
pub const NAME: &str = "mountaincar";

/// Engine force per unit of action.
pub const FORCE: Scalar = 0.001;
/// Gravity.
pub const GRAVITY: Scalar = 0.0025;
/// Leftmost position.
pub const MIN_POSITION: Scalar = -1.2;
/// Rightmost position.
pub const MAX_POSITION: Scalar = 0.6;
/// Speed limit.
pub const MAX_SPEED: Scalar = 0.07;
/// Goal position.
pub const GOAL_POSITION: Scalar = 0.5;
/// Goal velocity (reached when at least this).
pub const GOAL_VELOCITY: Scalar = 0.0;

const LOWER: [Scalar; 3] = [MIN_POSITION, -MAX_SPEED, 0.0];
const UPPER: [Scalar; 3] = [MAX_POSITION, MAX_SPEED, 300.0];

/// Mountain Car: state `(position, velocity, t)`, 3 actions (push left, none, right).
#[derive(Debug, Default, Clone, Copy)]
pub struct MountainCar;

impl MountainCar {
    /// The environment (it has no parameters).
    pub const fn new() -> Self {
        MountainCar
    }

    /// Gymnasium's physics step on `(position, velocity)`, in its operation order.
    pub fn physics(position: Scalar, velocity: Scalar, action: usize) -> (Scalar, Scalar) {
        // Gymnasium: `velocity += (action - 1) * force + cos(3 * position) * (-gravity)`,
        // i.e. the two terms are summed first (floating-point association matters).
        let mut v =
            velocity + ((action as Scalar - 1.0) * FORCE + (3.0 * position).cos() * (-GRAVITY));
        v = v.clamp(-MAX_SPEED, MAX_SPEED);
        let mut p = position + v;
        p = p.clamp(MIN_POSITION, MAX_POSITION);
        if p == MIN_POSITION && v < 0.0 {
            v = 0.0;
        }
        (p, v)
    }

    /// Gymnasium's termination: the car at the goal position with non-negative velocity.
    pub fn at_goal(position: Scalar, velocity: Scalar) -> bool {
        position >= GOAL_POSITION && velocity >= GOAL_VELOCITY
    }
}

impl Task for MountainCar {
    fn name(&self) -> &str {
        NAME
    }
    fn state_dim(&self) -> usize {
        3
    }
    fn action_space(&self) -> &ActionSpace {
        &ACTIONS
    }
    fn lower(&self) -> &[Scalar] {
        &LOWER
    }
    fn upper(&self) -> &[Scalar] {
        &UPPER
    }
    fn horizon(&self) -> usize {
        300
    }
    fn time_feature(&self) -> Option<usize> {
        Some(2)
    }

    fn is_goal(&self, s: &[Scalar]) -> bool {
        Self::at_goal(s[0], s[1])
    }
}

impl Environment for MountainCar {
    fn reset(&self, rng: &mut Rng, out: &mut [Scalar]) {
        out[0] = rng.random_range(-0.6..-0.4);
        out[1] = 0.0;
        out[2] = 0.0;
    }

    fn step(&self, s: &[Scalar], action: usize, next: &mut [Scalar]) -> (Scalar, bool) {
        let (p, v) = Self::physics(s[0], s[1], action);
        next[0] = p;
        next[1] = v;
        next[2] = s[2] + 1.0;
        (-1.0, self.is_terminal(next))
    }
}
