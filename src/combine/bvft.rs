//! BVFT, batch value-function tournament (Xie and Jiang 2021; Zhang and Jiang 2021): pick
//! one candidate Q function from logged transitions alone, by pairwise projected Bellman
//! errors on a discretisation of the two candidates' values (docs/method.md §16).
//!
//! For candidate `k` at logged transition `i` let `q_k(i) = Q_k(s_i, a_i)` and its
//! Bellman target `T_k(i) = r_i + gamma (1 - done_i) E_{a' ~ pi} Q_k(s'_i, a')` (policy
//! evaluation: the expectation under the evaluated policy, not a max). At a resolution
//! `eps`, each candidate's values are cut into bins of width `eps` from the lowest value
//! of any candidate; a pair `(k, l)` partitions the transitions into cells of equal
//! `(bin_k, bin_l)`, and `loss_eps(k; l) = sqrt(mean_i (q_k(i) - mean_cell(i) T_k)^2)`,
//! the error of `q_k` against its target projected onto functions constant on the
//! cells. Candidate `k` scores `min_eps [max_l loss_eps(k; l) + c eps]` (the authors'
//! rule for choosing the resolution, with `c = 1`: the `eps` term bounds what the
//! discretisation itself can cost), and the lowest score is selected (the lowest index
//! among ties).

use std::collections::HashMap;

use crate::checked::Checked;
use crate::{Error, Result, Scalar};

/// BVFT's settings.
#[derive(Clone, Debug, PartialEq)]
pub struct BvftConfig {
    /// Resolutions tried, as fractions of the range of every candidate's values on the
    /// data (each in `(0, 1]`).
    pub resolutions: Vec<Scalar>,
    /// Weight `c` of the resolution in a candidate's score.
    pub penalty: Scalar,
}

impl Default for BvftConfig {
    fn default() -> Self {
        BvftConfig {
            resolutions: vec![0.005, 0.01, 0.02, 0.05, 0.1, 0.2],
            penalty: 1.0,
        }
    }
}

impl BvftConfig {
    /// Validates the settings.
    ///
    /// # Errors
    /// If there is no resolution, one lies outside `(0, 1]`, or the penalty is negative
    /// or not finite.
    pub fn check(&self) -> Result<Checked<BvftConfig>> {
        if self.resolutions.is_empty() {
            return Err(Error::config("resolutions", "need at least one"));
        }
        if let Some(r) = self.resolutions.iter().find(|r| !(**r > 0.0 && **r <= 1.0)) {
            return Err(Error::config(
                "resolutions",
                format!("{r} is not in (0, 1]"),
            ));
        }
        if !(self.penalty >= 0.0 && self.penalty.is_finite()) {
            return Err(Error::config(
                "penalty",
                format!("must be finite and >= 0, got {}", self.penalty),
            ));
        }
        Ok(Checked::after_check(self.clone()))
    }
}

/// The logged transitions and every candidate's values on them.
#[derive(Clone, Copy, Debug)]
pub struct BvftData<'a> {
    /// `q[k][i]`: candidate `k`'s `Q(s_i, a_i)`.
    pub q: &'a [Vec<Scalar>],
    /// `next_value[k][i]`: candidate `k`'s `E_{a' ~ pi} Q(s'_i, a')` (ignored where the
    /// transition is terminal).
    pub next_value: &'a [Vec<Scalar>],
    /// Each transition's reward.
    pub rewards: &'a [Scalar],
    /// Whether each transition's next state is terminal.
    pub done: &'a [bool],
    /// Discount factor.
    pub gamma: Scalar,
}

/// BVFT's choice and the scores behind it.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BvftSelection {
    /// Index of the selected candidate.
    pub selected: usize,
    /// Each candidate's score (lower is better).
    pub scores: Vec<Scalar>,
    /// The absolute resolution at which each candidate's score was reached.
    pub resolution: Vec<Scalar>,
    /// The absolute resolutions tried.
    pub resolutions: Vec<Scalar>,
}

impl BvftData<'_> {
    /// Shapes agree and every value is finite; returns (candidates, transitions).
    fn check(&self) -> Result<(usize, usize)> {
        let k = self.q.len();
        let n = self.rewards.len();
        if k == 0 || n == 0 {
            return Err(Error::input(
                "bvft",
                "need at least one candidate and one transition",
            ));
        }
        if self.next_value.len() != k {
            return Err(Error::shape(
                "bvft next values",
                format!("{k} candidates"),
                self.next_value.len(),
            ));
        }
        if self.done.len() != n {
            return Err(Error::shape(
                "bvft done flags",
                format!("{n} transitions"),
                self.done.len(),
            ));
        }
        for (what, rows) in [("q", self.q), ("next values", self.next_value)] {
            for (c, row) in rows.iter().enumerate() {
                if row.len() != n {
                    return Err(Error::shape(
                        format!("bvft {what} of candidate {c}"),
                        format!("{n} transitions"),
                        row.len(),
                    ));
                }
                if let Some(i) = row.iter().position(|v| !v.is_finite()) {
                    return Err(Error::input(
                        format!("bvft {what} of candidate {c}, transition {i}"),
                        "not a finite number",
                    ));
                }
            }
        }
        if let Some(i) = self.rewards.iter().position(|v| !v.is_finite()) {
            return Err(Error::input(
                format!("bvft reward of transition {i}"),
                "not a finite number",
            ));
        }
        if !(0.0..=1.0).contains(&self.gamma) {
            return Err(Error::config(
                "gamma",
                format!("must lie in [0, 1], got {}", self.gamma),
            ));
        }
        Ok((k, n))
    }

    /// Candidate `k`'s Bellman targets.
    fn targets(&self, k: usize) -> Vec<Scalar> {
        (0..self.rewards.len())
            .map(|i| {
                let next = if self.done[i] {
                    0.0
                } else {
                    self.next_value[k][i]
                };
                self.rewards[i] + self.gamma * next
            })
            .collect()
    }
}

/// `loss(k; l)` and `loss(l; k)` on the cells of equal `(bin_k, bin_l)`.
fn pair_losses(
    bins: (&[u64], &[u64]),
    q: (&[Scalar], &[Scalar]),
    t: (&[Scalar], &[Scalar]),
) -> (Scalar, Scalar) {
    let n = q.0.len();
    let mut cells: HashMap<(u64, u64), (Scalar, Scalar, usize)> = HashMap::new();
    for i in 0..n {
        let cell = cells.entry((bins.0[i], bins.1[i])).or_insert((0.0, 0.0, 0));
        cell.0 += t.0[i];
        cell.1 += t.1[i];
        cell.2 += 1;
    }
    let (mut a, mut b) = (0.0, 0.0);
    for i in 0..n {
        let (s0, s1, count) = cells[&(bins.0[i], bins.1[i])];
        let m = count as Scalar;
        a += (q.0[i] - s0 / m).powi(2);
        b += (q.1[i] - s1 / m).powi(2);
    }
    ((a / n as Scalar).sqrt(), (b / n as Scalar).sqrt())
}

/// Selects one candidate by BVFT (see the [module documentation](self)).
///
/// # Errors
/// If the config is invalid, the data's shapes disagree, a value is not finite or
/// `gamma` is outside `[0, 1]`.
pub fn bvft(data: &BvftData<'_>, config: &Checked<BvftConfig>) -> Result<BvftSelection> {
    let (k, _) = data.check()?;
    let targets: Vec<Vec<Scalar>> = (0..k).map(|c| data.targets(c)).collect();
    let (lo, hi) = data
        .q
        .iter()
        .flatten()
        .fold((Scalar::INFINITY, Scalar::NEG_INFINITY), |(lo, hi), &v| {
            (lo.min(v), hi.max(v))
        });
    // All candidates constant and equal: any width gives one bin.
    let range = if hi > lo { hi - lo } else { 1.0 };
    let resolutions: Vec<Scalar> = config.resolutions.iter().map(|f| f * range).collect();
    let mut scores = vec![Scalar::INFINITY; k];
    let mut at = vec![resolutions[0]; k];
    for &eps in &resolutions {
        let bins: Vec<Vec<u64>> = data
            .q
            .iter()
            .map(|row| {
                row.iter()
                    .map(|v| ((v - lo) / eps).floor() as u64)
                    .collect()
            })
            .collect();
        let mut worst = vec![0.0 as Scalar; k];
        for a in 0..k {
            for b in a..k {
                let (la, lb) = pair_losses(
                    (&bins[a], &bins[b]),
                    (&data.q[a], &data.q[b]),
                    (&targets[a], &targets[b]),
                );
                worst[a] = worst[a].max(la);
                worst[b] = worst[b].max(lb);
            }
        }
        for c in 0..k {
            let score = worst[c] + config.penalty * eps;
            if score < scores[c] {
                scores[c] = score;
                at[c] = eps;
            }
        }
    }
    let selected = (0..k).fold(0, |best, c| if scores[c] < scores[best] { c } else { best });
    Ok(BvftSelection {
        selected,
        scores,
        resolution: at,
        resolutions,
    })
}
