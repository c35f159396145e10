//! Order statistics and spreads with the conventions of docs/method.md §1: medians of an
//! even count average the two middle values, standard deviations divide by `n - 1`, and
//! quantiles interpolate linearly between order statistics (numpy's default, Hyndman-Fan
//! type 7). [`query_medians`] is every method's per-tuple estimate.
//!
//! Every function takes **sorted** values: callers sort once and reuse the order, which
//! also makes every result independent of the order of ensemble members (bit for bit).

use crate::Scalar;
use crate::predictions::Predictions;

/// Median of sorted values (mean of the two middle ones for an even count).
///
/// # Panics
/// If `sorted` is empty.
#[track_caller]
pub fn median_sorted(sorted: &[Scalar]) -> Scalar {
    let n = sorted.len();
    assert!(n > 0, "median of no values");
    if n % 2 == 1 {
        sorted[n / 2]
    } else {
        0.5 * (sorted[n / 2 - 1] + sorted[n / 2])
    }
}

/// Sample standard deviation (divides by `n - 1`) of sorted values.
///
/// # Panics
/// If fewer than two values are given.
#[track_caller]
pub fn std_sorted(sorted: &[Scalar]) -> Scalar {
    let n = sorted.len();
    assert!(n >= 2, "a sample standard deviation needs two values");
    let mean = sorted.iter().sum::<Scalar>() / n as Scalar;
    let ss: Scalar = sorted.iter().map(|v| (v - mean) * (v - mean)).sum();
    (ss / (n - 1) as Scalar).sqrt()
}

/// The `p`-quantile of sorted values, linear between order statistics (type 7):
/// `h = (n - 1) p`, `x[floor h] + (h - floor h) (x[floor h + 1] - x[floor h])`.
///
/// ```
/// use ssw::combine::stats::quantile_sorted;
/// // numpy.quantile([1, 2, 4, 8], 0.2) == 1.6
/// assert!((quantile_sorted(&[1.0, 2.0, 4.0, 8.0], 0.2) - 1.6).abs() < 1e-12);
/// ```
///
/// # Panics
/// If `sorted` is empty or `p` is outside `[0, 1]`.
#[track_caller]
pub fn quantile_sorted(sorted: &[Scalar], p: Scalar) -> Scalar {
    let n = sorted.len();
    assert!(n > 0, "quantile of no values");
    assert!((0.0..=1.0).contains(&p), "quantile level outside [0, 1]");
    let h = (n - 1) as Scalar * p;
    let lo = h.floor() as usize;
    if lo + 1 >= n {
        return sorted[n - 1];
    }
    let frac = h - lo as Scalar;
    sorted[lo] + frac * (sorted[lo + 1] - sorted[lo])
}

/// Sorts a slice of finite values in place.
pub fn sort(values: &mut [Scalar]) {
    values.sort_unstable_by(|a, b| a.total_cmp(b));
}

/// Median and sample standard deviation of one tuple's member predictions, computed on
/// the sorted values (so the member order cannot matter). `buf` must have one slot per
/// member.
///
/// # Panics
/// If `buf` and `members` differ in length, or there are fewer than two members.
#[track_caller]
pub fn summarize(members: &[Scalar], buf: &mut [Scalar]) -> (Scalar, Scalar) {
    buf.copy_from_slice(members);
    sort(buf);
    (median_sorted(buf), std_sorted(buf))
}

/// The median over members of every query of `p`: a method's per-tuple estimate.
///
/// # Panics
/// If `p` has queries but no members.
#[track_caller]
pub fn query_medians(p: &Predictions) -> Vec<Scalar> {
    let mut buf = vec![0.0; p.members()];
    (0..p.queries())
        .map(|i| {
            buf.copy_from_slice(p.query(i));
            sort(&mut buf);
            median_sorted(&buf)
        })
        .collect()
}

/// The median and sample standard deviation over members of every query of `p`.
///
/// # Panics
/// If `p` has queries and fewer than two members.
#[track_caller]
pub fn query_summaries(p: &Predictions) -> (Vec<Scalar>, Vec<Scalar>) {
    let mut buf = vec![0.0; p.members()];
    (0..p.queries())
        .map(|i| summarize(p.query(i), &mut buf))
        .unzip()
}
