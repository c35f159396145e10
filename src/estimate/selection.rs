//! Judging a method by how well it ranks and picks candidate policies whose true values
//! are known (docs/method.md §19), with the metrics of the DOPE benchmark (Fu et al.,
//! ICLR 2021): absolute error normalised by the range of true values, Spearman's rank
//! correlation, and regret@k (how much value the best of a method's top `k` picks leaves
//! behind, normalised the same way); each with a percentile interval from resampling
//! the policies.
//!
//! ```
//! use ssw::estimate::selection::{regret_at, spearman};
//!
//! let truth = [1.0, 2.0, 3.0, 4.0];
//! let estimates = [1.5, 1.0, 3.5, 3.0]; // ranks the best second
//! assert_eq!(regret_at(&estimates, &truth, 1), Some(1.0 / 3.0));
//! assert_eq!(regret_at(&estimates, &truth, 2), Some(0.0));
//! assert!((spearman(&estimates, &truth) - 0.6).abs() < 1e-12);
//! ```

use rand::RngExt;
use serde::{Deserialize, Serialize};

use crate::Scalar;
use crate::combine::stats::{quantile_sorted, sort};
use crate::seed::stream;

/// Spearman rank correlation (average ranks for ties); NaN when either side is constant.
pub fn spearman(a: &[Scalar], b: &[Scalar]) -> Scalar {
    fn ranks(v: &[Scalar]) -> Vec<Scalar> {
        let mut idx: Vec<usize> = (0..v.len()).collect();
        idx.sort_by(|&i, &j| v[i].total_cmp(&v[j]));
        let mut r = vec![0.0; v.len()];
        let mut i = 0;
        while i < idx.len() {
            let mut j = i;
            while j + 1 < idx.len() && v[idx[j + 1]] == v[idx[i]] {
                j += 1;
            }
            for &k in &idx[i..=j] {
                r[k] = (i + j) as Scalar / 2.0 + 1.0;
            }
            i = j + 1;
        }
        r
    }
    let (ra, rb) = (ranks(a), ranks(b));
    let n = ra.len() as Scalar;
    let (ma, mb) = (ra.iter().sum::<Scalar>() / n, rb.iter().sum::<Scalar>() / n);
    let cov: Scalar = ra.iter().zip(&rb).map(|(x, y)| (x - ma) * (y - mb)).sum();
    let va: Scalar = ra.iter().map(|x| (x - ma).powi(2)).sum();
    let vb: Scalar = rb.iter().map(|y| (y - mb).powi(2)).sum();
    if va == 0.0 || vb == 0.0 {
        Scalar::NAN
    } else {
        cov / (va * vb).sqrt()
    }
}

/// `max(truth) - min(truth)`, or `None` when it is not positive (nothing to normalise by).
fn truth_range(truth: &[Scalar]) -> Option<Scalar> {
    let hi = truth
        .iter()
        .copied()
        .fold(Scalar::NEG_INFINITY, Scalar::max);
    let lo = truth.iter().copied().fold(Scalar::INFINITY, Scalar::min);
    (hi - lo > 0.0 && (hi - lo).is_finite()).then_some(hi - lo)
}

/// The mean over policies of `|estimate - truth|`, divided by the range of the true
/// values; `None` for a range of 0 or mismatched lengths.
pub fn normalized_abs_error(estimates: &[Scalar], truth: &[Scalar]) -> Option<Scalar> {
    if estimates.len() != truth.len() || truth.is_empty() {
        return None;
    }
    let range = truth_range(truth)?;
    let total: Scalar = estimates
        .iter()
        .zip(truth)
        .map(|(e, t)| (e - t).abs())
        .sum();
    Some(total / truth.len() as Scalar / range)
}

/// Regret@k: the best true value minus the best true value among the `k` policies the
/// estimates rank highest (ties broken by order), divided by the range of true values;
/// `None` for a range of 0, `k` of 0 or mismatched lengths.
pub fn regret_at(estimates: &[Scalar], truth: &[Scalar], k: usize) -> Option<Scalar> {
    if estimates.len() != truth.len() || k == 0 {
        return None;
    }
    let range = truth_range(truth)?;
    let best = truth
        .iter()
        .copied()
        .fold(Scalar::NEG_INFINITY, Scalar::max);
    let picked = ranking(estimates)
        .into_iter()
        .take(k)
        .map(|i| truth[i])
        .fold(Scalar::NEG_INFINITY, Scalar::max);
    Some((best - picked) / range)
}

/// The policies' indices from the highest estimate to the lowest (ties by index; a NaN
/// estimate last).
pub fn ranking(estimates: &[Scalar]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..estimates.len()).collect();
    let key = |i: usize| {
        let v = estimates[i];
        if v.is_nan() { Scalar::NEG_INFINITY } else { v }
    };
    order.sort_by(|&i, &j| key(j).total_cmp(&key(i)).then(i.cmp(&j)));
    order
}

/// A metric's value on every policy and its percentile interval over resamples of the
/// policies (`None` where the metric is undefined, e.g. a range of 0).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MetricInterval {
    /// On the policies as given.
    pub value: Option<Scalar>,
    /// The resamples' `(1 - level) / 2` and `(1 + level) / 2` quantiles, over the
    /// resamples where the metric is defined.
    pub interval: Option<(Scalar, Scalar)>,
    /// Resamples where it was defined.
    pub resamples: usize,
}

/// DOPE's metrics of one method over candidate policies with known values.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SelectionMetrics {
    /// [`normalized_abs_error`].
    pub normalized_abs_error: MetricInterval,
    /// [`spearman`].
    pub spearman: MetricInterval,
    /// [`regret_at`] 1.
    pub regret_at_1: MetricInterval,
    /// [`regret_at`] `k`.
    pub regret_at_k: MetricInterval,
    /// The `k` of `regret_at_k`.
    pub k: usize,
}

/// How [`selection_metrics`] resamples the policies: `resamples` draws of as many
/// policies with replacement, from the stream `(seed, label)`, percentile intervals at
/// `level`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PolicyResampling<'a> {
    /// Number of resamples.
    pub resamples: usize,
    /// Two-sided level of the intervals.
    pub level: Scalar,
    /// Master seed.
    pub seed: u64,
    /// The stream's identity.
    pub label: &'a str,
}

/// DOPE's metrics of `estimates` against `truth` (one per policy, same order), `k` for
/// regret@k, with intervals from `resampling`.
pub fn selection_metrics(
    estimates: &[Scalar],
    truth: &[Scalar],
    k: usize,
    resampling: PolicyResampling<'_>,
) -> SelectionMetrics {
    let n = truth.len();
    let metrics = |e: &[Scalar], t: &[Scalar]| -> [Option<Scalar>; 4] {
        let rho = spearman(e, t);
        [
            normalized_abs_error(e, t),
            (!rho.is_nan()).then_some(rho),
            regret_at(e, t, 1),
            regret_at(e, t, k),
        ]
    };
    let full = metrics(estimates, truth);
    let mut draws: [Vec<Scalar>; 4] = Default::default();
    let mut rng = stream(resampling.seed, resampling.label);
    let (mut e, mut t) = (vec![0.0; n], vec![0.0; n]);
    for _ in 0..resampling.resamples {
        for j in 0..n {
            let i = rng.random_range(0..n);
            (e[j], t[j]) = (estimates[i], truth[i]);
        }
        for (d, m) in draws.iter_mut().zip(metrics(&e, &t)) {
            d.extend(m);
        }
    }
    let [nae, rho, r1, rk] = std::array::from_fn(|m| {
        let mut d = std::mem::take(&mut draws[m]);
        sort(&mut d);
        let p = 0.5 - 0.5 * resampling.level;
        MetricInterval {
            value: full[m],
            interval: (!d.is_empty())
                .then(|| (quantile_sorted(&d, p), quantile_sorted(&d, 1.0 - p))),
            resamples: d.len(),
        }
    });
    SelectionMetrics {
        normalized_abs_error: nae,
        spearman: rho,
        regret_at_1: r1,
        regret_at_k: rk,
        k,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn perfect_ranking_has_no_regret_and_full_correlation() {
        let truth = [3.0, 1.0, 2.0];
        let m = selection_metrics(
            &truth,
            &truth,
            2,
            PolicyResampling {
                resamples: 200,
                level: 0.9,
                seed: 1,
                label: "test",
            },
        );
        assert_eq!(m.regret_at_1.value, Some(0.0));
        assert_eq!(m.normalized_abs_error.value, Some(0.0));
        assert!((m.spearman.value.unwrap() - 1.0).abs() < 1e-12);
        // Every resample with two distinct values still ranks perfectly.
        let (lo, hi) = m.spearman.interval.unwrap();
        assert!((lo - 1.0).abs() < 1e-12 && (hi - 1.0).abs() < 1e-12);
        assert!(
            m.regret_at_1.resamples < 200,
            "one-value resamples are undefined"
        );
    }

    #[test]
    fn reversed_ranking_has_full_regret() {
        let truth = [1.0, 2.0, 3.0];
        let est = [3.0, 2.0, 1.0];
        assert_eq!(regret_at(&est, &truth, 1), Some(1.0));
        assert_eq!(regret_at(&est, &truth, 3), Some(0.0));
        assert!((spearman(&est, &truth) + 1.0).abs() < 1e-12);
        assert_eq!(normalized_abs_error(&est, &truth), Some(4.0 / 3.0 / 2.0));
        assert_eq!(regret_at(&est, &[1.0, 1.0, 1.0], 1), None);
        assert_eq!(ranking(&[1.0, Scalar::NAN, 2.0, 2.0]), vec![2, 3, 0, 1]);
    }
}
