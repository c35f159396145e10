//! OPERA (Nie, Chandak, Yuan, Badrinath, Flet-Berliac and Brunskill, NeurIPS 2024):
//! global weights over `K` estimators that minimise a bootstrap estimate of the mean
//! squared error of their weighted sum (docs/method.md §15).
//!
//! With `V_k` estimator `k`'s estimate on the full data and `V_k^b` its estimate on
//! resample `b` (of `m` of the `n` data units), the MSE matrix is
//! `A_kl = (m / n) mean_b (V_k^b - V_k)(V_l^b - V_l)`, and the weights solve
//! `min alpha^T A alpha` subject to `sum alpha = 1`, signs unconstrained. Where `A` is
//! invertible that is `A^-1 1 / (1^T A^-1 1)`. Where it is singular (a duplicate
//! estimator, an estimator that never moves), the same formula with the pseudo-inverse
//! when `1` lies in the range of `A` (duplicates then share their weight, so the combined
//! estimate is unchanged), and otherwise the minimum-norm weights of zero estimated MSE,
//! `P 1 / (1^T P 1)` with `P` the projection onto the null space of `A`.

use faer::{Mat, Side};

use crate::{Error, Result, Scalar};

/// Eigenvalues below this fraction of the largest count as zero.
const RELATIVE_RANK_TOLERANCE: Scalar = 1e-10;

/// How the weights were solved for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OperaSolve {
    /// `A` invertible: `A^-1 1 / (1^T A^-1 1)`.
    Inverse,
    /// `A` singular with `1` in its range: the pseudo-inverse in the same formula.
    PseudoInverse,
    /// `1` has a part in the null space of `A`: weights of zero estimated MSE.
    NullSpace,
}

/// OPERA's weights and what they rest on.
#[derive(Clone, Debug, PartialEq)]
pub struct OperaWeights {
    /// One weight per estimator, summing to 1.
    pub alpha: Vec<Scalar>,
    /// The bootstrap MSE matrix `A`, row-major `K x K`.
    pub mse: Vec<Scalar>,
    /// The bootstrap estimate of the combined estimate's MSE, `alpha^T A alpha`.
    pub combined_mse: Scalar,
    /// How the weights were solved for.
    pub solve: OperaSolve,
}

impl OperaWeights {
    /// The weighted sum `sum_k alpha_k x_k` of one value per estimator.
    ///
    /// # Panics
    /// If `values` does not hold one value per estimator.
    #[track_caller]
    pub fn apply(&self, values: &[Scalar]) -> Scalar {
        assert_eq!(values.len(), self.alpha.len(), "one value per estimator");
        self.alpha.iter().zip(values).map(|(a, v)| a * v).sum()
    }
}

/// The bootstrap MSE matrix `A` (row-major) of `full` estimates and `bootstrap[k][b]`
/// resampled ones, scaled by `resample_fraction = m / n`.
fn mse_matrix(
    full: &[Scalar],
    bootstrap: &[Vec<Scalar>],
    resample_fraction: Scalar,
) -> Result<Vec<Scalar>> {
    let k = full.len();
    if k == 0 {
        return Err(Error::input("opera", "no estimator to weigh"));
    }
    if bootstrap.len() != k {
        return Err(Error::shape(
            "opera bootstrap estimates",
            format!("{k} estimators"),
            bootstrap.len(),
        ));
    }
    let b = bootstrap[0].len();
    if b == 0 {
        return Err(Error::input("opera", "no bootstrap estimate"));
    }
    for (i, row) in bootstrap.iter().enumerate() {
        if row.len() != b {
            return Err(Error::input(
                format!("opera bootstrap estimates of estimator {i}"),
                format!("{} resamples, estimator 0 has {b}", row.len()),
            ));
        }
        if let Some(j) = row.iter().position(|v| !v.is_finite()) {
            return Err(Error::input(
                format!("opera bootstrap estimate {j} of estimator {i}"),
                "not a finite number",
            ));
        }
    }
    if let Some(i) = full.iter().position(|v| !v.is_finite()) {
        return Err(Error::input(
            format!("opera full-data estimate of estimator {i}"),
            "not a finite number",
        ));
    }
    if !(resample_fraction > 0.0 && resample_fraction <= 1.0) {
        return Err(Error::config(
            "resample_fraction",
            format!("must lie in (0, 1], got {resample_fraction}"),
        ));
    }
    let scale = resample_fraction / b as Scalar;
    let mut a = vec![0.0; k * k];
    for i in 0..k {
        for j in 0..=i {
            let s: Scalar = (0..b)
                .map(|r| (bootstrap[i][r] - full[i]) * (bootstrap[j][r] - full[j]))
                .sum();
            a[i * k + j] = scale * s;
            a[j * k + i] = scale * s;
        }
    }
    Ok(a)
}

/// OPERA's weights over `full.len()` estimators: `full[k]` is estimator `k`'s estimate
/// on the full data, `bootstrap[k][b]` its estimate on resample `b`, each resample
/// holding `resample_fraction` of the data units (1 for the usual same-size bootstrap).
///
/// ```
/// use ssw::combine::opera::opera_weights;
/// // Two estimators, the first twice as far off across resamples, uncorrelated:
/// // A = diag(4, 1), so alpha = (1/4, 1) / (5/4).
/// let w = opera_weights(&[1.0, 2.0], &[vec![3.0, -1.0], vec![3.0, 3.0]], 1.0).unwrap();
/// assert!((w.alpha[0] - 0.2).abs() < 1e-12 && (w.alpha[1] - 0.8).abs() < 1e-12);
/// assert!((w.apply(&[1.0, 2.0]) - 1.8).abs() < 1e-12);
/// ```
///
/// # Errors
/// If there is no estimator or resample, the bootstrap rows are ragged or not one per
/// estimator, a value is not finite, or `resample_fraction` is outside `(0, 1]`.
pub fn opera_weights(
    full: &[Scalar],
    bootstrap: &[Vec<Scalar>],
    resample_fraction: Scalar,
) -> Result<OperaWeights> {
    let a = mse_matrix(full, bootstrap, resample_fraction)?;
    weights_of(a, full.len())
}

/// [`opera_weights`] with the MSE matrix shrunk towards its diagonal, for more
/// estimators than resamples can determine the off-diagonal of (docs/method.md §20):
/// `A* = (1 - lambda) A + lambda diag(A)`, with the intensity of Schafer and Strimmer
/// (2005, target D), `lambda = sum_{i != j} Var(A_ij) / sum_{i != j} A_ij^2` clipped to
/// `[0, 1]`, `Var(A_ij)` the variance of the mean of the resamples' products. Returns the
/// weights (their `mse` the shrunk matrix) and `lambda`.
///
/// # Errors
/// As [`opera_weights`], and with fewer than two resamples.
pub fn shrunk_opera_weights(
    full: &[Scalar],
    bootstrap: &[Vec<Scalar>],
    resample_fraction: Scalar,
) -> Result<(OperaWeights, Scalar)> {
    let mut a = mse_matrix(full, bootstrap, resample_fraction)?;
    let (k, b) = (full.len(), bootstrap[0].len());
    if b < 2 {
        return Err(Error::input(
            "opera",
            "shrinkage needs two resamples or more",
        ));
    }
    let (mut var_sum, mut square_sum) = (0.0, 0.0);
    for i in 0..k {
        for j in 0..k {
            if i == j {
                continue;
            }
            let products: Vec<Scalar> = (0..b)
                .map(|r| {
                    resample_fraction * (bootstrap[i][r] - full[i]) * (bootstrap[j][r] - full[j])
                })
                .collect();
            let mean = a[i * k + j];
            let spread: Scalar = products.iter().map(|p| (p - mean).powi(2)).sum();
            var_sum += spread / (b * (b - 1)) as Scalar;
            square_sum += mean * mean;
        }
    }
    let lambda = if square_sum > 0.0 {
        (var_sum / square_sum).clamp(0.0, 1.0)
    } else {
        0.0
    };
    for i in 0..k {
        for j in 0..k {
            if i != j {
                a[i * k + j] *= 1.0 - lambda;
            }
        }
    }
    Ok((weights_of(a, k)?, lambda))
}

/// The weights of the `k x k` MSE matrix `a`, with the combined estimate's MSE.
fn weights_of(a: Vec<Scalar>, k: usize) -> Result<OperaWeights> {
    let (alpha, solve) = solve_weights(&a, k)?;
    let combined_mse = (0..k)
        .map(|i| {
            (0..k)
                .map(|j| alpha[i] * a[i * k + j] * alpha[j])
                .sum::<Scalar>()
        })
        .sum::<Scalar>()
        .max(0.0);
    Ok(OperaWeights {
        alpha,
        mse: a,
        combined_mse,
        solve,
    })
}

/// The weights minimising `alpha^T A alpha` subject to `sum alpha = 1` for a symmetric
/// positive semi-definite `k x k` matrix `a` (row-major), solved as the [module
/// documentation](self) says. Scaling `a` does not change them.
///
/// # Errors
/// If `a` is not `k x k` with finite entries, or has no eigendecomposition.
pub fn solve_weights(a: &[Scalar], k: usize) -> Result<(Vec<Scalar>, OperaSolve)> {
    if k == 0 || a.len() != k * k {
        return Err(Error::shape(
            "opera MSE matrix",
            format!("{k} x {k}"),
            a.len(),
        ));
    }
    if a.iter().any(|v| !v.is_finite()) {
        return Err(Error::input(
            "opera MSE matrix",
            "not every entry is finite",
        ));
    }
    let mat = Mat::from_fn(k, k, |i, j| a[i * k + j]);
    let eigen = mat.self_adjoint_eigen(Side::Lower).map_err(|e| {
        Error::input(
            "opera",
            format!("the MSE matrix has no eigendecomposition: {e:?}"),
        )
    })?;
    let (u, s) = (eigen.U(), eigen.S().column_vector());
    let largest = (0..k).map(|i| s[i].abs()).fold(0.0, Scalar::max);
    let zero = |x: Scalar| x <= RELATIVE_RANK_TOLERANCE * largest;
    // 1 in the eigenbasis: c_i = u_i^T 1.
    let coords: Vec<Scalar> = (0..k).map(|i| (0..k).map(|r| u[(r, i)]).sum()).collect();
    let null_part: Scalar = (0..k)
        .filter(|&i| zero(s[i]))
        .map(|i| coords[i] * coords[i])
        .sum();
    let (raw, solve): (Vec<Scalar>, _) = if null_part > RELATIVE_RANK_TOLERANCE * k as Scalar {
        // Zero-MSE weights exist: the projection of 1 onto the null space.
        let v = (0..k)
            .map(|r| {
                (0..k)
                    .filter(|&i| zero(s[i]))
                    .map(|i| u[(r, i)] * coords[i])
                    .sum()
            })
            .collect();
        (v, OperaSolve::NullSpace)
    } else {
        let v = (0..k)
            .map(|r| {
                (0..k)
                    .filter(|&i| !zero(s[i]))
                    .map(|i| u[(r, i)] * coords[i] / s[i])
                    .sum()
            })
            .collect();
        let solve = if (0..k).any(|i| zero(s[i])) {
            OperaSolve::PseudoInverse
        } else {
            OperaSolve::Inverse
        };
        (v, solve)
    };
    let total: Scalar = raw.iter().sum();
    Ok((raw.iter().map(|x| x / total).collect(), solve))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The shrinkage intensity and matrix against a direct computation on a small case.
    #[test]
    fn shrinkage_matches_a_direct_computation() {
        let full = [0.0, 1.0, 2.0];
        let boot = vec![
            vec![1.0, -1.0, 0.5],
            vec![1.5, 0.0, 1.0],
            vec![2.0, 2.5, 1.0],
        ];
        let (w, lambda) = shrunk_opera_weights(&full, &boot, 1.0).unwrap();
        let x: Vec<Vec<f64>> = (0..3)
            .map(|r| (0..3).map(|i| boot[i][r] - full[i]).collect())
            .collect();
        let s = |i: usize, j: usize| x.iter().map(|x| x[i] * x[j]).sum::<f64>() / 3.0;
        let (mut var, mut sq) = (0.0, 0.0);
        for i in 0..3 {
            for j in 0..3 {
                if i != j {
                    let m = s(i, j);
                    var += x.iter().map(|x| (x[i] * x[j] - m).powi(2)).sum::<f64>() / 6.0;
                    sq += m * m;
                }
            }
        }
        let want = (var / sq).clamp(0.0, 1.0);
        assert!(
            (lambda - want).abs() < 1e-12 && lambda > 0.0,
            "{lambda} {want}"
        );
        for i in 0..3 {
            for j in 0..3 {
                let f = if i == j { 1.0 } else { 1.0 - want };
                assert!((w.mse[i * 3 + j] - f * s(i, j)).abs() < 1e-12);
            }
        }
        assert!((w.alpha.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    }

    /// Eight estimators on five resamples: the raw matrix is singular (weights of zero
    /// estimated MSE), the shrunk one invertible.
    #[test]
    fn more_estimators_than_resamples_solve_by_inverse_once_shrunk() {
        let full: Vec<f64> = (0..8).map(|k| k as f64).collect();
        let boot: Vec<Vec<f64>> = (0..8)
            .map(|k| {
                (0..5)
                    .map(|b| k as f64 + ((k * 7 + b * 3) % 5) as f64 - 2.0 + 0.1 * b as f64)
                    .collect()
            })
            .collect();
        assert_ne!(
            opera_weights(&full, &boot, 1.0).unwrap().solve,
            OperaSolve::Inverse
        );
        let (w, lambda) = shrunk_opera_weights(&full, &boot, 1.0).unwrap();
        assert!(lambda > 0.0 && lambda <= 1.0);
        assert_eq!(w.solve, OperaSolve::Inverse);
    }
}
