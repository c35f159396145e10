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

use serde::{Deserialize, Serialize};

use crate::Scalar;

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
