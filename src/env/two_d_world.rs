//! 2DWorld (docs/method.md §2.1): a point mass on `[0, 5]^2` steering to the upper-right cell of a
//! 6x6 grid past a hazard in the middle.

use rand::RngExt;

use super::action_space::ActionSpace;
use super::task::{Environment, Task};
use crate::Scalar;
use crate::seed::Rng;

/// The environment's actions.
static ACTIONS: ActionSpace = ActionSpace::Discrete(9);

/// The environment's name on the command line and in file paths.
pub const NAME: &str = "2dworld";

/// Width of a grid cell.
const CELL: Scalar = 5.0 / 6.0;
/// Acceleration per unit of action.
pub const FORCE: Scalar = 0.001;
/// Speed limit per axis.
pub const MAX_SPEED: Scalar = 0.1;
/// The goal: x and y both at least this (the upper-right cell).
pub const GOAL: Scalar = 25.0 / 6.0;
/// Reward of the step that reaches the goal.
pub const GOAL_REWARD: Scalar = 10.0;

/// Penalty per cell, `PENALTY[j][i]` for row `j` (y, 0 at the bottom) and column `i`
/// (x). Cell (5, 5) is the goal; its entry is never used.
pub const PENALTY: [[Scalar; 6]; 6] = [
    [-1.0, -1.0, -1.0, -1.0, -1.0, -1.0],
    [-1.0, -1.0, -2.0, -2.0, -1.0, -1.0],
    [-1.0, -2.0, -4.0, -4.0, -2.0, -1.0],
    [-1.0, -2.0, -4.0, -4.0, -2.0, -1.0],
    [-1.0, -1.0, -2.0, -2.0, -1.0, -1.0],
    [-1.0, -1.0, -1.0, -1.0, -1.0, GOAL_REWARD],
];

/// 2DWorld: state `(x, y, vx, vy, t)`, 9 actions `3 (ax + 1) + (ay + 1)`.
#[derive(Debug, Default, Clone, Copy)]
pub struct TwoDWorld;

const LOWER: [Scalar; 5] = [0.0, 0.0, -MAX_SPEED, -MAX_SPEED, 0.0];
const UPPER: [Scalar; 5] = [5.0, 5.0, MAX_SPEED, MAX_SPEED, 300.0];

impl TwoDWorld {
    /// The environment (it has no parameters).
    pub const fn new() -> Self {
        TwoDWorld
    }

    /// The acceleration `(ax, ay)` in `{-1, 0, 1}^2` of action index `k`.
    pub fn action_components(k: usize) -> (i32, i32) {
        ((k / 3) as i32 - 1, (k % 3) as i32 - 1)
    }

    /// The grid cell `(i, j)` holding position `(x, y)`.
    pub fn cell(x: Scalar, y: Scalar) -> (usize, usize) {
        let idx = |p: Scalar| ((p / CELL).floor().max(0.0) as usize).min(5);
        (idx(x), idx(y))
    }

    /// Whether a position is in the goal.
    pub fn in_goal(x: Scalar, y: Scalar) -> bool {
        x >= GOAL && y >= GOAL
    }

    /// The reward of arriving at `(x, y)`.
    pub fn reward_at(x: Scalar, y: Scalar) -> Scalar {
        if Self::in_goal(x, y) {
            GOAL_REWARD
        } else {
            let (i, j) = Self::cell(x, y);
            PENALTY[j][i]
        }
    }
}

/// One axis: accelerate, clamp the speed, move, stop at a wall.
fn axis(p: Scalar, v: Scalar, a: i32) -> (Scalar, Scalar) {
    let v = (v + Scalar::from(a) * FORCE).clamp(-MAX_SPEED, MAX_SPEED);
    let raw = p + v;
    if raw < 0.0 {
        (0.0, 0.0)
    } else if raw > 5.0 {
        (5.0, 0.0)
    } else {
        (raw, v)
    }
}

impl Task for TwoDWorld {
    fn name(&self) -> &str {
        NAME
    }
    fn state_dim(&self) -> usize {
        5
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
        Some(4)
    }

    fn is_goal(&self, s: &[Scalar]) -> bool {
        Self::in_goal(s[0], s[1])
    }
}

impl Environment for TwoDWorld {
    fn reset(&self, rng: &mut Rng, out: &mut [Scalar]) {
        out[0] = rng.random_range(0.0..CELL);
        out[1] = rng.random_range(0.0..CELL);
        out[2] = 0.0;
        out[3] = 0.0;
        out[4] = 0.0;
    }

    fn step(&self, s: &[Scalar], action: usize, next: &mut [Scalar]) -> (Scalar, bool) {
        let (ax, ay) = Self::action_components(action);
        let (x, vx) = axis(s[0], s[2], ax);
        let (y, vy) = axis(s[1], s[3], ay);
        next[0] = x;
        next[1] = y;
        next[2] = vx;
        next[3] = vy;
        next[4] = s[4] + 1.0;
        (Self::reward_at(x, y), self.is_terminal(next))
    }
}
