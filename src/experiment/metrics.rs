//! How far estimates are from ground truth.

use crate::Scalar;

/// Mean absolute error of estimates against ground truth.
pub fn mae(est: &[Scalar], truth: &[Scalar]) -> Scalar {
    est.iter()
        .zip(truth)
        .map(|(e, t)| (e - t).abs())
        .sum::<Scalar>()
        / truth.len().max(1) as Scalar
}
