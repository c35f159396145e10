//! FQE's stopping rule (docs/method.md §6), as a state machine over validation TD checks.
//!
//! With `m_i` the mean of the last five TD checks (defined for `i >= 5`, checks counted
//! from 1), training converges at the first check `i >= 6` with `|m_i - m_{i-1}| < tol`.
//! Independently, a member diverges at once when its TD is non-finite or exceeds
//! `diverge_factor` times the lowest TD so far, floored at `diverge_floor` (a deviation,
//! docs/method.md §14: without a floor, a near-perfect fit whose TD reached 1e-4 is
//! flagged as diverged by ordinary noise of 0.01). Which checked net a member keeps is
//! its keep rule's choice (`ssw::ope::fqe::KeepRule`).

use serde::{Deserialize, Serialize};

use crate::Scalar;

/// Which stopping rule FQE applies.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StopRule {
    /// The paper's moving-mean rule (the default).
    Paper,
    /// Train for the full step budget.
    None,
}

/// Why a member stopped training.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    /// The moving mean of the TD error settled (docs/method.md §6).
    Converged,
    /// The TD error became non-finite or exploded.
    Diverged,
    /// The step budget ran out.
    Capped,
}

/// What to do after a TD check.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Decision {
    /// Keep training.
    Continue,
    /// Stop, for this reason.
    Stop(StopReason),
}

/// The stopping rule's state across checks.
#[derive(Clone, Debug)]
pub struct StoppingRule {
    rule: StopRule,
    tol: Scalar,
    diverge_factor: Scalar,
    diverge_floor: Scalar,
    history: Vec<Scalar>,
    prev_mean: Option<Scalar>,
    best: Scalar,
    best_check: Option<usize>,
}

impl StoppingRule {
    /// A fresh rule.
    pub fn new(rule: StopRule, tol: Scalar, diverge_factor: Scalar, diverge_floor: Scalar) -> Self {
        StoppingRule {
            rule,
            tol,
            diverge_factor,
            diverge_floor,
            history: Vec::new(),
            prev_mean: None,
            best: Scalar::INFINITY,
            best_check: None,
        }
    }

    /// Records the TD error of the next check and decides.
    pub fn observe(&mut self, td: Scalar) -> Decision {
        self.history.push(td);
        let limit = self.diverge_factor * self.best.max(self.diverge_floor);
        if !td.is_finite() || (self.best.is_finite() && td > limit) {
            return Decision::Stop(StopReason::Diverged);
        }
        if td < self.best {
            self.best = td;
            self.best_check = Some(self.history.len() - 1);
        }
        let i = self.history.len();
        if i < 5 {
            return Decision::Continue;
        }
        let mean = self.history[i - 5..].iter().sum::<Scalar>() / 5.0;
        let decision = match (self.rule, self.prev_mean) {
            (StopRule::Paper, Some(prev)) if (mean - prev).abs() < self.tol => {
                Decision::Stop(StopReason::Converged)
            }
            _ => Decision::Continue,
        };
        self.prev_mean = Some(mean);
        decision
    }

    /// The TD errors seen so far.
    pub fn history(&self) -> &[Scalar] {
        &self.history
    }

    /// Index (0-based) of the check with the lowest TD so far, if any.
    pub fn best_check(&self) -> Option<usize> {
        self.best_check
    }

    /// The lowest TD so far (`inf` before the first check).
    pub fn best_td(&self) -> Scalar {
        self.best
    }
}
