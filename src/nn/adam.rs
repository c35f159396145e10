//! The Adam optimizer with bias correction (Kingma & Ba), on flat parameter buffers.
//!
//! Per step `t` (from 1), for every parameter with gradient `g`:
//! `m = b1 m + (1 - b1) g`, `v = b2 v + (1 - b2) g^2`,
//! `p -= lr * (m / (1 - b1^t)) / (sqrt(v / (1 - b2^t)) + eps)`.

use serde::{Deserialize, Serialize};

use super::float::Float;
use super::params::Params;
use super::simd::widest;
use crate::checked::Checked;
use crate::{Error, Result, Scalar};

/// Adam's hyperparameters. Defaults: lr 1e-3, betas 0.9 / 0.999, eps 1e-8 (docs/method.md §3).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct AdamConfig {
    /// Learning rate.
    pub lr: Scalar,
    /// Decay of the first moment.
    pub beta1: Scalar,
    /// Decay of the second moment.
    pub beta2: Scalar,
    /// Added to the denominator.
    pub eps: Scalar,
}

impl Default for AdamConfig {
    fn default() -> Self {
        AdamConfig {
            lr: 1e-3,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
        }
    }
}

impl AdamConfig {
    /// The default configuration with learning rate `lr`.
    pub fn with_lr(lr: Scalar) -> Self {
        AdamConfig {
            lr,
            ..Self::default()
        }
    }

    /// Validates every field.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] naming the first field out of
    /// range.
    pub fn check(&self) -> Result<Checked<AdamConfig>> {
        if !(self.lr.is_finite() && self.lr > 0.0) {
            return Err(Error::config("adam.lr", "must be finite and > 0"));
        }
        for (name, b) in [("adam.beta1", self.beta1), ("adam.beta2", self.beta2)] {
            if !(0.0..1.0).contains(&b) {
                return Err(Error::config(name, "must lie in [0, 1)"));
            }
        }
        if !(self.eps.is_finite() && self.eps > 0.0) {
            return Err(Error::config("adam.eps", "must be finite and > 0"));
        }
        Ok(Checked::after_check(*self))
    }
}

/// Moments below this magnitude are stored as zero (in either precision: `1e-30` is a
/// normal `f32`).
///
/// Moments of parameters whose gradients stop flowing decay geometrically into the
/// subnormal range, where x86 arithmetic is about 100x slower: measured on the MBE net,
/// steps slowed from 0.52 ms to 2.0 ms over 40k steps. Against `eps = 1e-8` in the
/// denominator such a moment changes an update by at most 1e-22.
pub const MOMENT_FLUSH: Scalar = 1e-30;

#[inline(always)]
fn flush<T: Float>(x: T, below: T) -> T {
    if x.abs() < below { T::ZERO } else { x }
}

/// Adam's state for one set of parameters.
#[derive(Clone, Debug)]
pub struct Adam<T: Float = f64> {
    config: AdamConfig,
    m: Vec<T>,
    v: Vec<T>,
    t: u64,
}

impl<T: Float> Adam<T> {
    /// A fresh optimizer for parameters of `params`' size.
    pub fn new(config: &Checked<AdamConfig>, params: &Params<T>) -> Self {
        let n = params.as_slice().len();
        Adam {
            config: **config,
            m: vec![T::ZERO; n],
            v: vec![T::ZERO; n],
            t: 0,
        }
    }

    /// The configuration.
    pub fn config(&self) -> &AdamConfig {
        &self.config
    }

    /// Steps taken so far.
    pub fn steps(&self) -> u64 {
        self.t
    }

    /// One update of `params` with `grads` (same layout).
    ///
    /// # Panics
    /// If `params` or `grads` is not the size this optimizer was made for.
    #[track_caller]
    pub fn step(&mut self, params: &mut Params<T>, grads: &Params<T>) {
        let p = params.as_mut_slice();
        let g = grads.as_slice();
        assert_eq!(p.len(), self.m.len(), "Adam::step: parameter count changed");
        assert_eq!(g.len(), self.m.len(), "Adam::step: gradient count differs");
        self.t += 1;
        // The hyperparameters in the parameters' precision (the identity for f64).
        let c = self.config;
        let (lr, beta1, beta2, eps) = (
            T::from_f64(c.lr),
            T::from_f64(c.beta1),
            T::from_f64(c.beta2),
            T::from_f64(c.eps),
        );
        let below = T::from_f64(MOMENT_FLUSH);
        let one = T::ONE;
        let t = i32::try_from(self.t).unwrap_or(i32::MAX);
        let c1 = one / (one - beta1.powi(t));
        let c2 = one / (one - beta2.powi(t));
        let coeffs = Coeffs {
            lr,
            beta1,
            beta2,
            eps,
            below,
            c1,
            c2,
        };
        update(coeffs, p, g, &mut self.m, &mut self.v);
    }
}

/// The per-step constants of one Adam update, in the parameters' precision.
#[derive(Clone, Copy)]
struct Coeffs<T> {
    lr: T,
    beta1: T,
    beta2: T,
    eps: T,
    below: T,
    /// `1 / (1 - beta1^t)`.
    c1: T,
    /// `1 / (1 - beta2^t)`.
    c2: T,
}

/// The update of every parameter, in the widest vector registers that pay off (see
/// [`widest`]): the square root and division dominate, and run at the lane count.
fn update<T: Float>(c: Coeffs<T>, p: &mut [T], g: &[T], m: &mut [T], v: &mut [T]) {
    widest::<T, _>(
        #[inline(always)]
        || update_loop(c, p, g, m, v),
    );
}

/// Adam's update, written once; inlined into the version [`widest`] picks.
#[inline(always)]
fn update_loop<T: Float>(c: Coeffs<T>, p: &mut [T], g: &[T], m: &mut [T], v: &mut [T]) {
    let one = T::ONE;
    let n = p.len();
    let (g, m, v) = (&g[..n], &mut m[..n], &mut v[..n]);
    // An indexed loop over equal-length slices, which the compiler vectorizes.
    for i in 0..n {
        let gi = g[i];
        let mi = flush(c.beta1 * m[i] + (one - c.beta1) * gi, c.below);
        let vi = flush(c.beta2 * v[i] + (one - c.beta2) * gi * gi, c.below);
        m[i] = mi;
        v[i] = vi;
        p[i] -= c.lr * (mi * c.c1) / ((vi * c.c2).sqrt() + c.eps);
    }
}
