//! Means over seeds with two-sided 95% Student-t intervals ([`Interval`]), and the
//! verdict an interval gives on a claim: the statistics of every table over seeds.

use crate::Scalar;

/// The 0.975 quantile of Student's t with `df` degrees of freedom (the half-width factor
/// of a two-sided 95% interval), by bisection on the distribution function.
pub fn t_975(df: usize) -> Scalar {
    let df = df.max(1) as Scalar;
    let (mut lo, mut hi) = (0.0, 1000.0);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if t_cdf(mid, df) < 0.975 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// Student's t distribution function at `t >= 0`: `1 - I_x(df/2, 1/2) / 2` with
/// `x = df / (df + t^2)`.
fn t_cdf(t: Scalar, df: Scalar) -> Scalar {
    1.0 - 0.5 * incomplete_beta(df / (df + t * t), 0.5 * df, 0.5)
}

/// The regularized incomplete beta function `I_x(a, b)` (continued fraction, Lentz).
fn incomplete_beta(x: Scalar, a: Scalar, b: Scalar) -> Scalar {
    if x <= 0.0 {
        return 0.0;
    }
    if x >= 1.0 {
        return 1.0;
    }
    let ln_front = ln_gamma(a + b) - ln_gamma(a) - ln_gamma(b) + a * x.ln() + b * (1.0 - x).ln();
    if x > (a + 1.0) / (a + b + 2.0) {
        return 1.0 - incomplete_beta(1.0 - x, b, a);
    }
    let tiny = 1e-300;
    let (mut c, mut d) = (1.0, 1.0 - (a + b) * x / (a + 1.0));
    d = 1.0 / if d.abs() < tiny { tiny } else { d };
    let mut f = d;
    for m in 1..300 {
        let m = m as Scalar;
        for num in [
            m * (b - m) * x / ((a + 2.0 * m - 1.0) * (a + 2.0 * m)),
            -(a + m) * (a + b + m) * x / ((a + 2.0 * m) * (a + 2.0 * m + 1.0)),
        ] {
            d = 1.0 + num * d;
            d = 1.0 / if d.abs() < tiny { tiny } else { d };
            c = 1.0 + num / c;
            c = if c.abs() < tiny { tiny } else { c };
            f *= c * d;
        }
        if (c * d - 1.0).abs() < 1e-15 {
            break;
        }
    }
    ln_front.exp() * f / a
}

/// `ln Gamma(x)` for `x > 0` (Lanczos, g = 7, 9 terms).
fn ln_gamma(x: Scalar) -> Scalar {
    const G: [Scalar; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        let pi = std::f64::consts::PI;
        return (pi / (pi * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = G[0];
    let t = x + 7.5;
    for (i, g) in G.iter().enumerate().skip(1) {
        a += g / (x + i as Scalar);
    }
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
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
