//! Input scaling: the one fixed affine map of each feature from its declared bounds onto
//! `[-1, 1]` (docs/method.md §1). No data statistics are used, so scaling is deterministic.

use serde::{Deserialize, Serialize};

use crate::{Error, Result, Scalar};

/// Maps each feature from `[lo, hi]` onto `[-1, 1]` and back.
///
/// ```
/// let s = ssw::scaling::FeatureScaler::new(vec![0.0, -1.0], vec![5.0, 1.0]).unwrap();
/// let mut out = [0.0; 2];
/// s.scale_into(&[2.5, 1.0], &mut out);
/// assert_eq!(out, [0.0, 1.0]);
/// ```
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FeatureScaler {
    lo: Vec<Scalar>,
    hi: Vec<Scalar>,
}

impl FeatureScaler {
    /// A scaler for features with bounds `lo[i] < hi[i]`, all finite.
    pub fn new(lo: Vec<Scalar>, hi: Vec<Scalar>) -> Result<Self> {
        if lo.len() != hi.len() {
            return Err(Error::shape("feature bounds", lo.len(), hi.len()));
        }
        for (i, (l, h)) in lo.iter().zip(&hi).enumerate() {
            if !(l.is_finite() && h.is_finite() && l < h) {
                return Err(Error::config(
                    format!("bounds[{i}]"),
                    format!("need finite lo < hi, got [{l}, {h}]"),
                ));
            }
        }
        Ok(FeatureScaler { lo, hi })
    }

    /// Number of features.
    pub fn dim(&self) -> usize {
        self.lo.len()
    }

    /// Lower bounds.
    pub fn lo(&self) -> &[Scalar] {
        &self.lo
    }

    /// Upper bounds.
    pub fn hi(&self) -> &[Scalar] {
        &self.hi
    }

    /// Scales feature `i`.
    #[inline]
    pub fn scale(&self, i: usize, x: Scalar) -> Scalar {
        2.0 * (x - self.lo[i]) / (self.hi[i] - self.lo[i]) - 1.0
    }

    /// Inverse of [`scale`](Self::scale).
    #[inline]
    pub fn unscale(&self, i: usize, z: Scalar) -> Scalar {
        self.lo[i] + (z + 1.0) * 0.5 * (self.hi[i] - self.lo[i])
    }

    /// Scales a whole state into `out`.
    ///
    /// # Panics
    /// If `x` or `out` does not have [`dim`](Self::dim) entries.
    #[track_caller]
    pub fn scale_into(&self, x: &[Scalar], out: &mut [Scalar]) {
        assert_eq!(x.len(), self.dim(), "scale_into: wrong state width");
        assert_eq!(out.len(), self.dim(), "scale_into: wrong output width");
        for (i, (o, &v)) in out.iter_mut().zip(x).enumerate() {
            *o = self.scale(i, v);
        }
    }
}
