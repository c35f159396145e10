//! Weight initialization: truncated normal with variance `1 / fan_in` (docs/method.md §3).
//!
//! A weight is `z * sqrt(1 / fan_in) / 0.87962566103423978`, where `z` is a standard
//! normal redrawn until `|z| <= 2`. Truncating at two standard deviations shrinks the
//! standard deviation to `0.8796...`; dividing by it restores variance `1 / fan_in`.
//! Biases start at zero.

use rand_distr::{Distribution, StandardNormal};

use super::float::Float;
use crate::Scalar;

/// Standard deviation of a standard normal truncated to `[-2, 2]`.
pub const TRUNCATED_STD: Scalar = 0.879_625_661_034_239_8;

/// Where the standard normal is truncated, in standard deviations.
pub const TRUNCATION: Scalar = 2.0;

/// One standard normal draw, redrawn until it lies within [`TRUNCATION`].
pub fn standard_truncated<R: rand::Rng + ?Sized>(rng: &mut R) -> Scalar {
    loop {
        let z: Scalar = StandardNormal.sample(rng);
        if z.abs() <= TRUNCATION {
            return z;
        }
    }
}

/// One weight for a layer with `fan_in` inputs: truncated normal, variance `1 / fan_in`.
pub fn weight<R: rand::Rng + ?Sized>(rng: &mut R, fan_in: usize) -> Scalar {
    standard_truncated(rng) * (1.0 / fan_in.max(1) as Scalar).sqrt() / TRUNCATED_STD
}

/// Fills `out` with weights for a layer with `fan_in` inputs. Weights are drawn in
/// `f64` and rounded to `T`, so a network's `f32` initialization is its `f64` one,
/// rounded, from the same random stream.
pub fn fill_weights<R: rand::Rng + ?Sized, T: Float>(rng: &mut R, fan_in: usize, out: &mut [T]) {
    for w in out {
        *w = T::from_f64(weight(rng, fan_in));
    }
}
