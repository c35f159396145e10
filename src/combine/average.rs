//! AVG, the paper's baseline combination: the plain mean of two methods' per-tuple
//! estimates (their ensemble medians), whatever their stability.

use crate::Scalar;

/// `(a_i + b_i) / 2` for every tuple.
///
/// ```
/// assert_eq!(ssw::combine::average(&[1.0, 4.0], &[3.0, 0.0]), vec![2.0, 2.0]);
/// ```
pub fn average(a: &[Scalar], b: &[Scalar]) -> Vec<Scalar> {
    a.iter().zip(b).map(|(x, y)| 0.5 * (x + y)).collect()
}
