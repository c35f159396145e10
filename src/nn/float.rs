//! The precision of the numeric core: [`Float`], implemented for `f32` and `f64`.
//!
//! The tape, networks, initialization, Adam and the estimators built on them are generic
//! over a [`Float`]; their type parameter defaults to `f64`, the precision of the
//! gradient checks, the policies and the data. [`Precision`] names the choice at run
//! time (`--precision f32|f64`); callers match on it once, at the top, to pick the
//! monomorphized code.
//!
//! Every conversion between the two precisions goes through [`Float::from_f64`] and
//! [`Float::to_f64`]: `f64 -> f32` rounds to nearest, `f32 -> f64` is exact, and for
//! `f64` both are the identity, so f64 code paths compute exactly what they computed
//! before the type parameter existed.
//!
//! ```
//! use ssw::nn::Float;
//!
//! fn halve<T: Float>(x: T) -> T {
//!     x * T::from_f64(0.5)
//! }
//! assert_eq!(halve(3.0f64), 1.5);
//! assert_eq!(halve(3.0f32).to_f64(), 1.5);
//! ```

use std::fmt::{Debug, Display};
use std::iter::Sum;
use std::ops::Neg;

use faer::traits::RealField;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

mod sealed {
    pub trait Sealed {}
    impl Sealed for f32 {}
    impl Sealed for f64 {}
}

/// A floating-point type the numeric core computes in: `f32` or `f64`.
///
/// Sealed: the crate's kernels, tolerances and serialization are tested for exactly
/// these two.
pub trait Float:
    RealField
    + Copy
    + Neg<Output = Self>
    + Default
    + Debug
    + Display
    + Send
    + Sync
    + Sum
    + for<'a> Sum<&'a Self>
    + Serialize
    + DeserializeOwned
    + sealed::Sealed
    + 'static
{
    /// Which precision this type is (its name on the command line and in results).
    const PRECISION: Precision;
    /// `0`.
    const ZERO: Self;
    /// `1`.
    const ONE: Self;
    /// Positive infinity.
    const INFINITY: Self;
    /// The nearest value to `x` (exact for `f64`).
    fn from_f64(x: f64) -> Self;
    /// The value as an `f64` (always exact).
    fn to_f64(self) -> f64;
    /// `n` rounded to this type (for means: `sum / n`).
    fn from_usize(n: usize) -> Self;
    /// Square root.
    fn sqrt(self) -> Self;
    /// Absolute value.
    fn abs(self) -> Self;
    /// The larger of the two (the other if one is NaN).
    fn max(self, other: Self) -> Self;
    /// The smaller of the two (the other if one is NaN).
    fn min(self, other: Self) -> Self;
    /// `self` limited to `[lo, hi]`.
    fn clamp(self, lo: Self, hi: Self) -> Self;
    /// `self` to the integer power `n`.
    fn powi(self, n: i32) -> Self;
    /// `e^self`.
    fn exp(self) -> Self;
    /// `ln(1 + self)`, accurate near 0.
    fn ln_1p(self) -> Self;
    /// Hyperbolic tangent.
    fn tanh(self) -> Self;
    /// Neither infinite nor NaN.
    fn is_finite(self) -> bool;
}

macro_rules! impl_float {
    ($t:ty, $p:expr) => {
        impl Float for $t {
            const PRECISION: Precision = $p;
            const ZERO: Self = 0.0;
            const ONE: Self = 1.0;
            const INFINITY: Self = <$t>::INFINITY;
            #[inline(always)]
            fn from_f64(x: f64) -> Self {
                x as $t
            }
            #[inline(always)]
            fn to_f64(self) -> f64 {
                self as f64
            }
            #[inline(always)]
            fn from_usize(n: usize) -> Self {
                n as $t
            }
            #[inline(always)]
            fn sqrt(self) -> Self {
                <$t>::sqrt(self)
            }
            #[inline(always)]
            fn abs(self) -> Self {
                <$t>::abs(self)
            }
            #[inline(always)]
            fn max(self, other: Self) -> Self {
                <$t>::max(self, other)
            }
            #[inline(always)]
            fn min(self, other: Self) -> Self {
                <$t>::min(self, other)
            }
            #[inline(always)]
            fn clamp(self, lo: Self, hi: Self) -> Self {
                <$t>::clamp(self, lo, hi)
            }
            #[inline(always)]
            fn powi(self, n: i32) -> Self {
                <$t>::powi(self, n)
            }
            #[inline(always)]
            fn exp(self) -> Self {
                <$t>::exp(self)
            }
            #[inline(always)]
            fn ln_1p(self) -> Self {
                <$t>::ln_1p(self)
            }
            #[inline(always)]
            fn tanh(self) -> Self {
                <$t>::tanh(self)
            }
            #[inline(always)]
            fn is_finite(self) -> bool {
                <$t>::is_finite(self)
            }
        }
    };
}

impl_float!(f32, Precision::F32);
impl_float!(f64, Precision::F64);

/// Copies `src` into `dst` (same length), each value rounded to `T`: a plain copy for
/// `f64`. How `f64` data enter a network of precision `T`.
pub fn cast_into<T: Float>(src: &[f64], dst: &mut [T]) {
    for (d, &s) in dst.iter_mut().zip(src) {
        *d = T::from_f64(s);
    }
}

/// `m` with every value rounded to `T` (a copy for `f64`).
pub fn cast_mat<T: Float>(m: faer::MatRef<'_, f64>) -> faer::Mat<T> {
    faer::Mat::from_fn(m.nrows(), m.ncols(), |i, j| T::from_f64(m[(i, j)]))
}

/// The precision of the networks and estimators of a run, chosen at run time.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum Precision {
    /// Single precision: networks, training and model rollouts in `f32`.
    #[cfg_attr(feature = "cli", value(help = "single precision"))]
    F32,
    /// Double precision (the default).
    #[cfg_attr(feature = "cli", value(help = "double precision"))]
    #[default]
    F64,
}

impl Precision {
    /// Whether this is the default precision (`f64`).
    pub fn is_default(&self) -> bool {
        *self == Precision::default()
    }

    /// `"f32"` or `"f64"`.
    pub fn name(self) -> &'static str {
        match self {
            Precision::F32 => "f32",
            Precision::F64 => "f64",
        }
    }
}

impl Display for Precision {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Precision {
    type Err = crate::Error;
    fn from_str(s: &str) -> crate::Result<Self> {
        match s {
            "f32" => Ok(Precision::F32),
            "f64" => Ok(Precision::F64),
            other => Err(crate::Error::config(
                "precision",
                format!("`{other}` is not a precision (expected f32 or f64)"),
            )),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn f64_conversions_are_the_identity() {
        for x in [0.1, -3.75e-300, 1e300, f64::MIN_POSITIVE] {
            assert_eq!(f64::from_f64(x).to_bits(), x.to_bits());
            assert_eq!(x.to_f64().to_bits(), x.to_bits());
        }
    }

    #[test]
    fn f32_rounds_to_nearest_and_widens_exactly() {
        let x = 0.1f64;
        let y = f32::from_f64(x);
        assert_eq!(y, 0.1f32);
        assert_eq!(y.to_f64(), 0.1f32 as f64);
        assert!((y.to_f64() - x).abs() <= x * f32::EPSILON as f64);
    }

    #[test]
    fn precision_names_round_trip() {
        for p in [Precision::F32, Precision::F64] {
            assert_eq!(p.name().parse::<Precision>().unwrap(), p);
        }
        assert!("f16".parse::<Precision>().is_err());
        assert_eq!(<f32 as Float>::PRECISION, Precision::F32);
    }
}
