//! Means over seeds with two-sided 95% Student-t intervals ([`Interval`]), and the
//! verdict an interval gives on a claim: the statistics of every table over seeds.

use crate::Scalar;
use crate::estimate::interval::t_quantile;

/// The 0.975 quantile of Student's t with `df` degrees of freedom (the half-width factor
/// of a two-sided 95% interval).
pub fn t_975(df: usize) -> Scalar {
    t_quantile(0.975, df)
}

/// A mean over seeds with its two-sided 95% Student-t interval (`n - 1` degrees of
/// freedom); the bounds are NaN for fewer than two seeds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Interval {
    /// Seeds.
    pub n: usize,
    /// The mean.
    pub mean: Scalar,
    /// Lower bound.
    pub lo: Scalar,
    /// Upper bound.
    pub hi: Scalar,
}

/// The mean of `values` with its interval. NaN values (a quantity a run did not
/// compute, such as BVFT's pick in results from before it) are left out.
pub fn interval(values: &[Scalar]) -> Interval {
    let values: Vec<Scalar> = values.iter().copied().filter(|v| !v.is_nan()).collect();
    let n = values.len();
    let mean = values.iter().sum::<Scalar>() / n.max(1) as Scalar;
    if n < 2 {
        return Interval {
            n,
            mean: if n == 0 { Scalar::NAN } else { mean },
            lo: Scalar::NAN,
            hi: Scalar::NAN,
        };
    }
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<Scalar>() / (n - 1) as Scalar;
    let half = t_975(n - 1) * (var / n as Scalar).sqrt();
    Interval {
        n,
        mean,
        lo: mean - half,
        hi: mean + half,
    }
}

impl Interval {
    /// The verdict on "the mean lies below `threshold`": `holds` if the whole interval
    /// does, `does not hold` if the whole interval lies above, else `undecided` (also
    /// with fewer than two values, which have no interval).
    pub fn verdict_below(&self, threshold: Scalar) -> &'static str {
        if self.hi < threshold {
            "holds"
        } else if self.lo > threshold {
            "does not hold"
        } else {
            "undecided"
        }
    }

    /// `mean [lo, hi]` to three decimals (`mean` alone for one seed, `-` for none).
    pub fn cell(&self) -> String {
        if self.n == 0 {
            "-".to_string()
        } else if self.lo.is_nan() {
            format!("{:.3}", self.mean)
        } else {
            format!("{:.3} [{:.3}, {:.3}]", self.mean, self.lo, self.hi)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Student-t quantiles against published values (scipy.stats.t.ppf(0.975, df)).
    #[test]
    fn t_quantiles_match_tables() {
        for (df, want) in [
            (1, 12.706_204_736),
            (2, 4.302_652_730),
            (4, 2.776_445_105),
            (9, 2.262_157_163),
            (29, 2.045_229_642),
            (1000, 1.962_339_081),
        ] {
            let t = t_975(df);
            assert!((t - want).abs() < 1e-6, "df {df}: {t} vs {want}");
        }
    }

    /// Mean 2, sample sd 1 over 3 values: half-width t(2) / sqrt(3).
    #[test]
    fn intervals_by_hand() {
        let i = interval(&[1.0, 2.0, 3.0]);
        let half = 4.302_652_730 / 3.0_f64.sqrt();
        assert!((i.mean - 2.0).abs() < 1e-12);
        assert!((i.hi - 2.0 - half).abs() < 1e-6 && (2.0 - i.lo - half).abs() < 1e-6);
        let one = interval(&[5.0]);
        assert_eq!(one.mean, 5.0);
        assert!(one.lo.is_nan() && one.cell() == "5.000");
    }
}
