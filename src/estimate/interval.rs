//! Intervals for a policy's value from bootstrap refits (docs/method.md §18): Student's
//! t quantiles (also the reproduction's intervals over seeds), and the interval of an
//! estimate whose refits on resampled data are known.
//!
//! ```
//! use ssw::estimate::interval::{bootstrap_interval, t_quantile};
//!
//! // 5 refits around an estimate of 10: half-width t(0.95, 4) times their spread.
//! let i = bootstrap_interval(10.0, vec![9.0, 9.5, 10.0, 10.5, 11.0], 0.9).unwrap();
//! let half = t_quantile(0.95, 4) * 0.625_f64.sqrt();
//! assert!((i.hi - 10.0 - half).abs() < 1e-12 && (10.0 - i.lo - half).abs() < 1e-12);
//! ```

use serde::{Deserialize, Serialize};

use crate::Scalar;

/// The `p` quantile of Student's t with `df` degrees of freedom, for `p` in `[0.5, 1)`,
/// by bisection on the distribution function.
pub fn t_quantile(p: Scalar, df: usize) -> Scalar {
    let df = df.max(1) as Scalar;
    let (mut lo, mut hi) = (0.0, 1000.0);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if t_cdf(mid, df) < p {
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

/// A value's interval from its bootstrap refits (docs/method.md §18): the estimate plus
/// or minus Student's t quantile (refits - 1 degrees of freedom) times the refits'
/// standard deviation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ValueInterval {
    /// Lower bound.
    pub lo: Scalar,
    /// Upper bound.
    pub hi: Scalar,
    /// The refits' sample standard deviation: the estimate's bootstrap standard error.
    pub se: Scalar,
    /// Each refit's value, in refit order.
    pub refits: Vec<Scalar>,
}

impl ValueInterval {
    /// Whether `value` lies inside (bounds included).
    pub fn covers(&self, value: Scalar) -> bool {
        self.lo <= value && value <= self.hi
    }

    /// `hi - lo`.
    pub fn width(&self) -> Scalar {
        self.hi - self.lo
    }
}

/// The two-sided interval at `level` (e.g. 0.9) around `estimate` from its `refits`
/// (see [`ValueInterval`]); `None` with fewer than two refits, a level outside `(0, 1)`,
/// or a value that is not finite.
pub fn bootstrap_interval(
    estimate: Scalar,
    refits: Vec<Scalar>,
    level: Scalar,
) -> Option<ValueInterval> {
    let n = refits.len();
    let finite = estimate.is_finite() && refits.iter().all(|v| v.is_finite());
    if n < 2 || !finite || !(level > 0.0 && level < 1.0) {
        return None;
    }
    let mean = refits.iter().sum::<Scalar>() / n as Scalar;
    let var = refits.iter().map(|v| (v - mean).powi(2)).sum::<Scalar>() / (n - 1) as Scalar;
    let se = var.sqrt();
    let half = t_quantile(0.5 + 0.5 * level, n - 1) * se;
    Some(ValueInterval {
        lo: estimate - half,
        hi: estimate + half,
        se,
        refits,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Student-t quantiles against published values (scipy.stats.t.ppf).
    #[test]
    fn t_quantiles_match_tables() {
        for (p, df, want) in [
            (0.975, 1, 12.706_204_736),
            (0.975, 4, 2.776_445_105),
            (0.95, 4, 2.131_846_786),
            (0.95, 9, 1.833_112_933),
            (0.95, 19, 1.729_132_812),
            (0.95, 1000, 1.646_379_117),
        ] {
            let t = t_quantile(p, df);
            assert!((t - want).abs() < 1e-6, "p {p} df {df}: {t} vs {want}");
        }
    }

    #[test]
    fn intervals_need_two_finite_refits_and_a_level() {
        assert!(bootstrap_interval(1.0, vec![1.0], 0.9).is_none());
        assert!(bootstrap_interval(1.0, vec![1.0, Scalar::NAN], 0.9).is_none());
        assert!(bootstrap_interval(1.0, vec![1.0, 2.0], 1.0).is_none());
        let i = bootstrap_interval(3.0, vec![1.0, 2.0], 0.9).unwrap();
        assert!(i.covers(3.0) && i.width() > 0.0 && i.lo < 3.0);
    }
}
