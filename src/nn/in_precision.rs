//! Values computed in either precision, chosen at run time: [`InPrecision`].
//!
//! The numeric core and the estimators are generic over a [`Float`]; the layers above them
//! (estimates, the paper's run, a user's evaluation) are not. They hold an
//! `InPrecision<F>`: the `f64` or the `f32` instance of a type generic over its precision,
//! named by a [`Family`] (`F::Of<f64>` or `F::Of<f32>`). The estimators' precision-free
//! types are such aliases (e.g. `ssw::ope::FittedFqe`), whose methods match on the variant
//! once and answer in `f64`.
//!
//! Serialized, an `InPrecision` is its inner value (so an `f64` artifact is exactly what the
//! generic type writes); read back, it needs to be told which precision it holds (see
//! [`InPrecision::precision`] and the artifact store of `ssw::experiment`).
//!
//! ```
//! use ssw::nn::{Family, Float, InPrecision, Precision};
//!
//! /// A vector of numbers in some precision.
//! struct Numbers;
//! impl Family for Numbers {
//!     type Of<T: Float> = Vec<T>;
//! }
//!
//! let x: InPrecision<Numbers> = InPrecision::F32(vec![0.5f32, 1.5]);
//! assert_eq!(x.precision(), Precision::F32);
//! let sum = match &x {
//!     InPrecision::F64(v) => v.iter().sum::<f64>(),
//!     InPrecision::F32(v) => v.iter().map(|&a| f64::from(a)).sum(),
//! };
//! assert_eq!(sum, 2.0);
//! ```

use std::fmt;

use serde::{Serialize, Serializer};

use super::float::{Float, Precision};

/// A type generic over its precision: `Of<f64>` and `Of<f32>` are its two instances.
pub trait Family {
    /// The instance in precision `T`.
    type Of<T: Float>;
}

/// A [`Float`] that tags the instances of a family: how generic code reaches the
/// instance in its own precision (`f32` and `f64` only, as `Float` is sealed).
pub trait PrecisionTag: Float {
    /// The value of `x` if it is in this precision.
    fn select<F: Family>(x: &InPrecision<F>) -> Option<&F::Of<Self>>;
    /// The value of `x` if it is in this precision.
    fn take<F: Family>(x: InPrecision<F>) -> Option<F::Of<Self>>;
    /// `x`, tagged with this precision.
    fn wrap<F: Family>(x: F::Of<Self>) -> InPrecision<F>;
}

macro_rules! impl_tag {
    ($t:ty, $variant:ident) => {
        impl PrecisionTag for $t {
            fn select<F: Family>(x: &InPrecision<F>) -> Option<&F::Of<Self>> {
                match x {
                    InPrecision::$variant(v) => Some(v),
                    _ => None,
                }
            }
            fn take<F: Family>(x: InPrecision<F>) -> Option<F::Of<Self>> {
                match x {
                    InPrecision::$variant(v) => Some(v),
                    _ => None,
                }
            }
            fn wrap<F: Family>(x: F::Of<Self>) -> InPrecision<F> {
                InPrecision::$variant(x)
            }
        }
    };
}

impl_tag!(f32, F32);
impl_tag!(f64, F64);

/// The `f64` or the `f32` instance of the family `F`.
pub enum InPrecision<F: Family> {
    /// Double precision.
    F64(F::Of<f64>),
    /// Single precision.
    F32(F::Of<f32>),
}

impl<F: Family> InPrecision<F> {
    /// Which precision this value is in.
    pub fn precision(&self) -> Precision {
        match self {
            InPrecision::F64(_) => Precision::F64,
            InPrecision::F32(_) => Precision::F32,
        }
    }
}

impl<F: Family> Clone for InPrecision<F>
where
    F::Of<f64>: Clone,
    F::Of<f32>: Clone,
{
    fn clone(&self) -> Self {
        match self {
            InPrecision::F64(x) => InPrecision::F64(x.clone()),
            InPrecision::F32(x) => InPrecision::F32(x.clone()),
        }
    }
}

impl<F: Family> fmt::Debug for InPrecision<F>
where
    F::Of<f64>: fmt::Debug,
    F::Of<f32>: fmt::Debug,
{
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            InPrecision::F64(x) => f.debug_tuple("F64").field(x).finish(),
            InPrecision::F32(x) => f.debug_tuple("F32").field(x).finish(),
        }
    }
}

impl<F: Family> PartialEq for InPrecision<F>
where
    F::Of<f64>: PartialEq,
    F::Of<f32>: PartialEq,
{
    fn eq(&self, other: &Self) -> bool {
        match (self, other) {
            (InPrecision::F64(a), InPrecision::F64(b)) => a == b,
            (InPrecision::F32(a), InPrecision::F32(b)) => a == b,
            _ => false,
        }
    }
}

/// The inner value, untagged: an `f64` value serializes exactly as its generic type does.
impl<F: Family> Serialize for InPrecision<F>
where
    F::Of<f64>: Serialize,
    F::Of<f32>: Serialize,
{
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        match self {
            InPrecision::F64(x) => x.serialize(serializer),
            InPrecision::F32(x) => x.serialize(serializer),
        }
    }
}

/// `$body` with `$x` bound to the inner value of `$value` (an [`InPrecision`] or a
/// reference to one), the same expression in both precisions.
macro_rules! each_precision {
    ($value:expr, $x:ident => $body:expr) => {
        match $value {
            $crate::nn::InPrecision::F64($x) => $body,
            $crate::nn::InPrecision::F32($x) => $body,
        }
    };
}

/// Like [`each_precision!`], wrapping the result back in the variant it came from.
macro_rules! map_precision {
    ($value:expr, $x:ident => $body:expr) => {
        match $value {
            $crate::nn::InPrecision::F64($x) => $crate::nn::InPrecision::F64($body),
            $crate::nn::InPrecision::F32($x) => $crate::nn::InPrecision::F32($body),
        }
    };
}

pub(crate) use {each_precision, map_precision};
