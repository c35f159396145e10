//! Picking the paper's five policies from DQN snapshots (docs/method.md §4).
//!
//! Every snapshot is evaluated twice from reset, over the same episode streams: greedy
//! (a candidate evaluation policy) and mixed with 25% random actions (a candidate
//! behavior policy; its visits to the hazard are counted). The rule, deterministic:
//! - `b1`: the best behavior value.
//! - `b2`: among the other seed's snapshots (any seed when there is one) with a behavior
//!   value within `b2_window` of `b1`'s, the one whose data visit the hazard (rewards
//!   below -1) most, ties to the better value. Without hazard (Mountain Car) that is the
//!   best value of that set.
//! - `e1`: the best greedy value (must beat both behaviors).
//! - `e3`: among greedy values below both behaviors, the one closest to 10 below the worse
//!   behavior (a worse policy that still acts, not a collapsed one).
//! - `e2`: the greedy value closest to the midpoint of `e1` and `e3`.
//!
//! The five come from five different snapshots. The roles are met when `e1` beats both
//! behaviors, `e3` is worse than both, and `e1 - e3 >= 10`.

use std::fmt;

use serde::{Deserialize, Serialize};

use crate::{Error, Scalar};

/// One of an environment's five policies: the two behavior policies whose data every
/// estimator learns from, and the three evaluation policies (docs/method.md §4).
/// Serialized and displayed as `b1`, `b2`, `e1`, `e2`, `e3`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    /// The better behavior policy (greedy DQN with 25% random actions).
    B1,
    /// The second behavior policy, from the other training seed.
    B2,
    /// The best evaluation policy (greedy).
    E1,
    /// The middle evaluation policy.
    E2,
    /// The worst evaluation policy.
    E3,
}

impl Role {
    /// Every role, in fixture order.
    pub const ALL: [Role; 5] = [Role::B1, Role::B2, Role::E1, Role::E2, Role::E3];
    /// The behavior policies, in order (their data sets are indexed so).
    pub const BEHAVIORS: [Role; 2] = [Role::B1, Role::B2];
    /// The evaluation policies, in order.
    pub const EVALUATIONS: [Role; 3] = [Role::E1, Role::E2, Role::E3];

    /// `b1`, `b2`, `e1`, `e2` or `e3`.
    pub fn name(self) -> &'static str {
        match self {
            Role::B1 => "b1",
            Role::B2 => "b2",
            Role::E1 => "e1",
            Role::E2 => "e2",
            Role::E3 => "e3",
        }
    }

    /// Whether it is a behavior policy.
    pub fn is_behavior(self) -> bool {
        matches!(self, Role::B1 | Role::B2)
    }

    /// Its position in [`Role::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }
}

impl fmt::Display for Role {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Role {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self, Error> {
        Role::ALL
            .into_iter()
            .find(|r| r.name() == s)
            .ok_or_else(|| Error::config("role", format!("{s:?} is not one of b1, b2, e1, e2, e3")))
    }
}

/// One snapshot's evaluations.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Candidate {
    /// Training seed.
    pub seed: u64,
    /// Environment steps when saved.
    pub step: usize,
    /// Mean discounted return of the greedy policy from reset.
    pub greedy_value: Scalar,
    /// Mean discounted return with 25% random actions.
    pub behavior_value: Scalar,
    /// Share of the behavior episodes' steps with reward below -1 (hazard visits).
    pub hazard_share: Scalar,
    /// The same share for the greedy episodes.
    pub greedy_hazard: Scalar,
}

/// Which candidate fills each role, and whether the constraints of docs/method.md §4 hold.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RolePick {
    /// Index of `b1`, `b2`, `e1`, `e2`, `e3` in the candidate list.
    pub b1: usize,
    /// See `b1`.
    pub b2: usize,
    /// See `b1`.
    pub e1: usize,
    /// See `b1`.
    pub e2: usize,
    /// See `b1`.
    pub e3: usize,
    /// Whether every role constraint holds.
    pub met: bool,
    /// The constraints that fail (empty when `met`).
    pub problems: Vec<String>,
}

impl RolePick {
    /// The candidate that fills `role`.
    pub fn candidate(&self, role: Role) -> usize {
        match role {
            Role::B1 => self.b1,
            Role::B2 => self.b2,
            Role::E1 => self.e1,
            Role::E2 => self.e2,
            Role::E3 => self.e3,
        }
    }
}

/// Picks the five policies (see the [module documentation](self)). `None` when there
/// are fewer than five candidates.
pub fn pick_roles(c: &[Candidate], b2_window: Scalar) -> Option<RolePick> {
    if c.len() < 5 {
        return None;
    }
    let by = |f: &dyn Fn(&Candidate) -> Scalar, pool: &[usize]| -> Option<usize> {
        pool.iter()
            .copied()
            .max_by(|&a, &b| f(&c[a]).total_cmp(&f(&c[b])).then(b.cmp(&a)))
    };
    let all: Vec<usize> = (0..c.len()).collect();
    let b1 = by(&|x| x.behavior_value, &all)?;
    let others: Vec<usize> = all
        .iter()
        .copied()
        .filter(|&i| i != b1 && c[i].seed != c[b1].seed)
        .collect();
    let pool = if others.is_empty() {
        all.iter().copied().filter(|&i| i != b1).collect()
    } else {
        others
    };
    let near: Vec<usize> = pool
        .iter()
        .copied()
        .filter(|&i| c[i].behavior_value >= c[b1].behavior_value - b2_window)
        .collect();
    let b2_pool = if near.is_empty() { pool } else { near };
    let b2 = by(&|x| x.hazard_share * 1e6 + x.behavior_value, &b2_pool)?;
    let (lo_b, hi_b) = (
        c[b1].behavior_value.min(c[b2].behavior_value),
        c[b1].behavior_value.max(c[b2].behavior_value),
    );
    let free: Vec<usize> = all
        .iter()
        .copied()
        .filter(|&i| i != b1 && i != b2)
        .collect();
    let e1 = by(&|x| x.greedy_value, &free)?;
    let free: Vec<usize> = free.into_iter().filter(|&i| i != e1).collect();
    let below: Vec<usize> = free
        .iter()
        .copied()
        .filter(|&i| c[i].greedy_value < lo_b)
        .collect();
    let e3 = if below.is_empty() {
        by(&|x| -x.greedy_value, &free)?
    } else {
        by(&|x| -(x.greedy_value - (lo_b - 10.0)).abs(), &below)?
    };
    let free: Vec<usize> = free.into_iter().filter(|&i| i != e3).collect();
    let mid = 0.5 * (c[e1].greedy_value + c[e3].greedy_value);
    let e2 = by(&|x| -(x.greedy_value - mid).abs(), &free)?;
    let problems = role_problems((lo_b, hi_b), (c[e1].greedy_value, c[e3].greedy_value));
    Some(RolePick {
        b1,
        b2,
        e1,
        e2,
        e3,
        met: problems.is_empty(),
        problems,
    })
}

/// The role constraints that fail, given the behaviors' value range and the best and
/// worst evaluation values.
fn role_problems((lo_b, hi_b): (Scalar, Scalar), (best, worst): (Scalar, Scalar)) -> Vec<String> {
    let mut problems = Vec::new();
    if best <= hi_b {
        problems.push(format!(
            "no evaluation policy beats both behaviors (best greedy {best:.2}, behaviors up to {hi_b:.2})"
        ));
    }
    if worst >= lo_b {
        problems.push(format!(
            "no evaluation policy is worse than both behaviors (worst greedy {worst:.2}, behaviors from {lo_b:.2})"
        ));
    }
    if best - worst < 10.0 {
        problems.push(format!(
            "evaluation values spread by {:.2} < 10",
            best - worst
        ));
    }
    problems
}
