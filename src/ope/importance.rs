//! Importance-sampling estimators of a policy's value from logged episodes
//! (docs/method.md §20): trajectory-wise IS, weighted IS, per-decision IS, weighted
//! per-decision IS, per-decision doubly robust and its weighted form (Thomas and Brunskill
//! 2016). They read, per logged step, the reward and the ratio `pi_e(a | s) / pi_b(a | s)`
//! of the logged action's probability (or density) under the evaluated and the behavior
//! policy; the doubly robust pair also reads a fitted `Q(s_t, a_t)` and `V(s_t) =
//! E_{a ~ pi_e} Q(s_t, a)`. This module owns only that arithmetic: where the ratios and
//! the Q come from is the caller's.
//!
//! With `rho_{i,t}` the product of episode `i`'s ratios up to step `t` (`rho_{i,-1} = 1`),
//! `G_i` its discounted return and `n` episodes:
//!
//! - IS: `(1/n) sum_i rho_{i,T_i} G_i`; WIS: `sum_i rho_{i,T_i} G_i / sum_i rho_{i,T_i}`;
//! - PDIS: `(1/n) sum_i sum_t gamma^t rho_{i,t} r_{i,t}`; WPDIS: the same with
//!   `rho_{i,t} / n` replaced by `w_{i,t} = rho_{i,t} / sum_j rho_{j,t}`;
//! - DR: `(1/n) sum_i sum_t gamma^t (rho_{i,t} (r_{i,t} - Q_{i,t}) + rho_{i,t-1} V_{i,t})`;
//!   WDR: the same with `w_{i,t}` (and `w_{i,-1} = 1/n`).
//!
//! An episode that ended before step `t` takes part in step `t`'s normalisers as an
//! absorbing state does: its last weight held, reward, `Q` and `V` zero.

use crate::{Error, Result, Scalar};

/// Which importance-sampling estimator (docs/method.md §20).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum IsEstimator {
    /// Trajectory-wise importance sampling.
    Is,
    /// Weighted (self-normalised) trajectory-wise importance sampling.
    Wis,
    /// Per-decision importance sampling.
    Pdis,
    /// Weighted per-decision importance sampling.
    Wpdis,
    /// Per-decision doubly robust.
    Dr,
    /// Weighted doubly robust.
    Wdr,
}

impl IsEstimator {
    /// Every estimator, in a fixed order.
    pub const ALL: [IsEstimator; 6] = [
        IsEstimator::Is,
        IsEstimator::Wis,
        IsEstimator::Pdis,
        IsEstimator::Wpdis,
        IsEstimator::Dr,
        IsEstimator::Wdr,
    ];

    /// Whether it reads a fitted Q ([`DrTerms`]).
    pub fn needs_q(self) -> bool {
        matches!(self, IsEstimator::Dr | IsEstimator::Wdr)
    }
}

/// Logged episodes as the importance-sampling estimators read them: per step (episodes'
/// steps contiguous, in order) its reward and its ratio `pi_e(a_t | s_t) / pi_b(a_t |
/// s_t)`. Built by [`IsLog::new`], which checks it.
#[derive(Clone, Debug, PartialEq)]
pub struct IsLog {
    rewards: Vec<Scalar>,
    ratios: Vec<Scalar>,
    /// First step of each episode, then the number of steps.
    bounds: Vec<usize>,
    gamma: Scalar,
}

/// Per logged step, a fitted `Q(s_t, a_t)` and `V(s_t) = E_{a ~ pi_e} Q(s_t, a)`: what the
/// doubly robust estimators add to the ratios.
#[derive(Clone, Copy, Debug)]
pub struct DrTerms<'a> {
    /// `Q(s_t, a_t)` per step.
    pub q: &'a [Scalar],
    /// `V(s_t)` per step.
    pub v: &'a [Scalar],
}

impl IsLog {
    /// Checks and holds the steps: `starts` the first step of each episode (0 first,
    /// strictly increasing, each below the number of steps).
    ///
    /// # Errors
    /// [`Error::InvalidInput`] if the lengths differ, there is no episode, `starts` is not
    /// as described, a reward is not finite, a ratio is negative or not finite, or
    /// `gamma` is not in (0, 1].
    pub fn new(
        rewards: Vec<Scalar>,
        ratios: Vec<Scalar>,
        starts: &[usize],
        gamma: Scalar,
    ) -> Result<Self> {
        let n = rewards.len();
        let what = "importance sampling";
        if ratios.len() != n {
            return Err(Error::input(
                what,
                format!("{} ratios for {n} rewards", ratios.len()),
            ));
        }
        if starts.first() != Some(&0) || n == 0 {
            return Err(Error::input(
                what,
                "needs at least one step, and the first episode at step 0",
            ));
        }
        if starts.windows(2).any(|w| w[0] >= w[1]) || starts.last().is_some_and(|&s| s >= n) {
            return Err(Error::input(
                what,
                "episode starts must increase and lie below the number of steps",
            ));
        }
        if let Some(i) = rewards.iter().position(|r| !r.is_finite()) {
            return Err(Error::input(
                what,
                format!("step {i}: reward is not finite"),
            ));
        }
        if let Some(i) = ratios.iter().position(|w| !(w.is_finite() && *w >= 0.0)) {
            return Err(Error::input(
                what,
                format!("step {i}: ratio {} is not finite and >= 0", ratios[i]),
            ));
        }
        if !(gamma > 0.0 && gamma <= 1.0) {
            return Err(Error::config("gamma", "must lie in (0, 1]"));
        }
        let mut bounds = starts.to_vec();
        bounds.push(n);
        Ok(IsLog {
            rewards,
            ratios,
            bounds,
            gamma,
        })
    }

    /// The log of a resample of its episodes, episode `i` taken `counts[i]` times (in
    /// order), with the step of this log each of its steps came from (to select per-step
    /// [`DrTerms`] alike).
    ///
    /// # Errors
    /// [`Error::InvalidInput`] if `counts` does not have one count per episode, or takes
    /// no episode.
    pub fn resample(&self, counts: &[usize]) -> Result<(IsLog, Vec<usize>)> {
        if counts.len() != self.episodes() {
            return Err(Error::input(
                "importance sampling",
                format!("{} counts for {} episodes", counts.len(), self.episodes()),
            ));
        }
        let (mut rows, mut bounds) = (Vec::new(), Vec::new());
        for (i, &c) in counts.iter().enumerate() {
            for _ in 0..c {
                bounds.push(rows.len());
                rows.extend(self.steps(i));
            }
        }
        if rows.is_empty() {
            return Err(Error::input(
                "importance sampling",
                "a resample of no episode",
            ));
        }
        bounds.push(rows.len());
        let log = IsLog {
            rewards: rows.iter().map(|&r| self.rewards[r]).collect(),
            ratios: rows.iter().map(|&r| self.ratios[r]).collect(),
            bounds,
            gamma: self.gamma,
        };
        Ok((log, rows))
    }

    /// Number of episodes.
    pub fn episodes(&self) -> usize {
        self.bounds.len() - 1
    }

    /// The steps of episode `i`.
    fn steps(&self, i: usize) -> std::ops::Range<usize> {
        self.bounds[i]..self.bounds[i + 1]
    }

    /// Each episode's cumulative weights `rho_{i,t}`, row by row as the steps.
    fn cumulative(&self) -> Vec<Scalar> {
        let mut rho = vec![0.0; self.ratios.len()];
        for i in 0..self.episodes() {
            let mut w = 1.0;
            for r in self.steps(i) {
                w *= self.ratios[r];
                rho[r] = w;
            }
        }
        rho
    }

    /// Each episode's final weight `rho_{i,T_i}`.
    pub fn final_weights(&self) -> Vec<Scalar> {
        let rho = self.cumulative();
        (0..self.episodes())
            .map(|i| rho[self.bounds[i + 1] - 1])
            .collect()
    }

    /// The effective sample size of the trajectory weights, `(sum rho)^2 / sum rho^2`
    /// (0 when every weight is 0): how many episodes the weighted estimate rests on.
    pub fn effective_sample_size(&self) -> Scalar {
        let w = self.final_weights();
        let (s, s2) = w.iter().fold((0.0, 0.0), |(s, s2), x| (s + x, s2 + x * x));
        if s2 > 0.0 { s * s / s2 } else { 0.0 }
    }

    /// The value `which` estimates.
    ///
    /// # Errors
    /// [`Error::InvalidInput`] if `which` needs [`DrTerms`] and `dr` is `None` or holds
    /// other than one finite `q` and `v` per step; a weighted estimator whose weights at
    /// some step are all 0 (no episode carries the evaluated policy's actions there).
    pub fn estimate(&self, which: IsEstimator, dr: Option<DrTerms<'_>>) -> Result<Scalar> {
        let n = self.episodes() as Scalar;
        match which {
            IsEstimator::Is => Ok(self.trajectory().iter().map(|(w, g)| w * g).sum::<Scalar>() / n),
            IsEstimator::Wis => {
                let t = self.trajectory();
                let total: Scalar = t.iter().map(|p| p.0).sum();
                if total <= 0.0 {
                    return Err(no_weight("every episode's weight is 0"));
                }
                Ok(t.iter().map(|(w, g)| w * g).sum::<Scalar>() / total)
            }
            IsEstimator::Pdis | IsEstimator::Wpdis | IsEstimator::Dr | IsEstimator::Wdr => {
                let terms = if which.needs_q() {
                    Some(self.checked_terms(dr)?)
                } else {
                    None
                };
                let weighted = matches!(which, IsEstimator::Wpdis | IsEstimator::Wdr);
                self.per_decision(weighted, terms)
            }
        }
    }

    /// Each episode's `(rho_{i,T_i}, G_i)`.
    fn trajectory(&self) -> Vec<(Scalar, Scalar)> {
        let w = self.final_weights();
        (0..self.episodes())
            .map(|i| {
                let mut disc = 1.0;
                let g = self
                    .steps(i)
                    .map(|r| {
                        let x = disc * self.rewards[r];
                        disc *= self.gamma;
                        x
                    })
                    .sum();
                (w[i], g)
            })
            .collect()
    }

    fn checked_terms<'a>(&self, dr: Option<DrTerms<'a>>) -> Result<DrTerms<'a>> {
        let n = self.rewards.len();
        let terms = dr.ok_or_else(|| Error::input("doubly robust", "needs Q and V per step"))?;
        if terms.q.len() != n || terms.v.len() != n {
            return Err(Error::input(
                "doubly robust",
                format!(
                    "{} Q and {} V values for {n} steps",
                    terms.q.len(),
                    terms.v.len()
                ),
            ));
        }
        if let Some(i) = (0..n).find(|&i| !(terms.q[i].is_finite() && terms.v[i].is_finite())) {
            return Err(Error::input(
                "doubly robust",
                format!("step {i}: Q or V is not finite"),
            ));
        }
        Ok(terms)
    }

    /// PDIS, WPDIS, DR or WDR: step by step across the episodes, each episode's weight
    /// at step `t` its own `rho_{i,t}` over `n` or, `weighted`, over the sum of every
    /// episode's (an ended episode's held at its last).
    fn per_decision(&self, weighted: bool, dr: Option<DrTerms<'_>>) -> Result<Scalar> {
        let rho = self.cumulative();
        let episodes = self.episodes();
        let longest = (0..episodes)
            .map(|i| self.steps(i).len())
            .max()
            .unwrap_or(0);
        // Per episode its weight before the current step (rho_{i,t-1}).
        let mut before = vec![1.0; episodes];
        let mut now = vec![0.0; episodes];
        let mut total_before = episodes as Scalar;
        let (mut value, mut disc) = (0.0, 1.0);
        for t in 0..longest {
            for i in 0..episodes {
                let r = self.bounds[i] + t;
                now[i] = if r < self.bounds[i + 1] {
                    rho[r]
                } else {
                    before[i]
                };
            }
            let total_now: Scalar = now.iter().sum();
            let norm_now = if weighted {
                total_now
            } else {
                episodes as Scalar
            };
            let norm_before = if weighted {
                total_before
            } else {
                episodes as Scalar
            };
            if weighted && total_now <= 0.0 {
                return Err(no_weight(&format!(
                    "every episode's weight at step {t} is 0"
                )));
            }
            let mut step = 0.0;
            for i in 0..episodes {
                let r = self.bounds[i] + t;
                if r >= self.bounds[i + 1] {
                    continue;
                }
                step += now[i] / norm_now * self.rewards[r];
                if let Some(d) = dr {
                    step += -now[i] / norm_now * d.q[r] + before[i] / norm_before * d.v[r];
                }
            }
            value += disc * step;
            disc *= self.gamma;
            std::mem::swap(&mut before, &mut now);
            total_before = total_now;
        }
        Ok(value)
    }
}

fn no_weight(why: &str) -> Error {
    Error::input(
        "weighted importance sampling",
        format!("{why}: the log holds no episode the evaluated policy could have taken"),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_logs_are_refused_with_the_step() {
        let ok = |r: Vec<Scalar>, w: Vec<Scalar>, s: &[usize]| IsLog::new(r, w, s, 0.9);
        assert!(ok(vec![1.0, 2.0], vec![1.0], &[0]).is_err());
        assert!(ok(vec![1.0, 2.0], vec![1.0, 1.0], &[1]).is_err());
        assert!(ok(vec![1.0, 2.0], vec![1.0, 1.0], &[0, 2]).is_err());
        let e = ok(vec![1.0, 2.0], vec![1.0, -0.5], &[0])
            .unwrap_err()
            .to_string();
        assert!(e.contains("step 1"), "{e}");
        assert!(IsLog::new(vec![1.0], vec![1.0], &[0], 0.0).is_err());
        let log = ok(vec![1.0, 2.0], vec![1.0, 1.0], &[0]).unwrap();
        assert!(log.estimate(IsEstimator::Dr, None).is_err());
        let zero = ok(vec![1.0, 2.0], vec![0.0, 0.0], &[0, 1]).unwrap();
        assert!(zero.estimate(IsEstimator::Wis, None).is_err());
        assert_eq!(zero.estimate(IsEstimator::Is, None).unwrap(), 0.0);
        assert_eq!(zero.effective_sample_size(), 0.0);
    }
}
