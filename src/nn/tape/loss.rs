//! Losses: the mean squared error, the mean Huber loss and the mean binary cross-entropy
//! of logits, as `1 x 1` nodes.

use super::{Buf, Op, Recorder, Rule, Sinks, Var, resolve};
use crate::nn::float::Float;

/// `mean((pred - target)^2)` over all entries: `1 x 1`.
#[derive(Clone, Copy, Debug)]
pub(super) struct Mse {
    pred: Var,
    target: Var,
}

/// Mean Huber loss of `pred - target` with threshold `delta`: `1 x 1`.
#[derive(Clone, Copy, Debug)]
pub(super) struct Huber<T> {
    pred: Var,
    target: Var,
    delta: T,
}

/// Mean binary cross-entropy of logits against targets in `[0, 1]`: `1 x 1`.
#[derive(Clone, Copy, Debug)]
pub(super) struct Bce {
    logits: Var,
    target: Var,
}

/// `ln(1 + e^z)`, without overflow for large `|z|`.
fn softplus<T: Float>(z: T) -> T {
    z.max(T::ZERO) + (-z.abs()).exp().ln_1p()
}

/// `1 / (1 + e^-z)`, without overflow for large `|z|`.
fn sigmoid<T: Float>(z: T) -> T {
    if z >= T::ZERO {
        T::ONE / (T::ONE + (-z).exp())
    } else {
        let e = z.exp();
        e / (T::ONE + e)
    }
}

impl<T: Float> Recorder<'_, T> {
    /// `mean(softplus(z) - y z)` over all entries: the binary cross-entropy of the
    /// probabilities `sigmoid(z)` against the targets `y` (in `[0, 1]`), computed from the
    /// logits `z` without overflow, as a `1 x 1` node.
    ///
    /// # Panics
    /// If the shapes differ.
    #[track_caller]
    pub fn bce_logits(&mut self, logits: Var, target: Var) -> Var {
        assert_eq!(
            self.shape(logits),
            self.shape(target),
            "bce_logits: shapes differ"
        );
        let ng = self.grad_flows(logits) || self.grad_flows(target);
        let i = self.push(Op::Bce(Bce { logits, target }), 1, 1, ng);
        let (ops, values, params, out) = self.split(i);
        let z = resolve(ops, values, params, logits).data;
        let y = resolve(ops, values, params, target).data;
        let s: T = z.iter().zip(y).map(|(&z, &y)| softplus(z) - y * z).sum();
        out[0] = s / T::from_usize(z.len().max(1));
        Var(i)
    }

    /// `mean((pred - target)^2)` over all entries, as a `1 x 1` node.
    ///
    /// # Panics
    /// If the shapes differ.
    #[track_caller]
    pub fn mse(&mut self, pred: Var, target: Var) -> Var {
        assert_eq!(self.shape(pred), self.shape(target), "mse: shapes differ");
        let ng = self.grad_flows(pred) || self.grad_flows(target);
        let i = self.push(Op::Mse(Mse { pred, target }), 1, 1, ng);
        let (ops, values, params, out) = self.split(i);
        let p = resolve(ops, values, params, pred).data;
        let t = resolve(ops, values, params, target).data;
        let s: T = p.iter().zip(t).map(|(&a, &b)| (a - b) * (a - b)).sum();
        out[0] = s / T::from_usize(p.len().max(1));
        Var(i)
    }

    /// Mean Huber loss of `pred - target` (quadratic within `delta`, linear beyond), as a
    /// `1 x 1` node.
    ///
    /// # Panics
    /// If the shapes differ or `delta <= 0`.
    #[track_caller]
    pub fn huber(&mut self, pred: Var, target: Var, delta: T) -> Var {
        assert_eq!(self.shape(pred), self.shape(target), "huber: shapes differ");
        assert!(delta > T::ZERO, "huber: delta must be positive");
        let ng = self.grad_flows(pred) || self.grad_flows(target);
        let op = Huber {
            pred,
            target,
            delta,
        };
        let i = self.push(Op::Huber(op), 1, 1, ng);
        let (ops, values, params, out) = self.split(i);
        let p = resolve(ops, values, params, pred).data;
        let t = resolve(ops, values, params, target).data;
        let half = T::from_f64(0.5);
        let s: T = p
            .iter()
            .zip(t)
            .map(|(&a, &b)| {
                let e = (a - b).abs();
                if e <= delta {
                    half * e * e
                } else {
                    delta * (e - half * delta)
                }
            })
            .sum();
        out[0] = s / T::from_usize(p.len().max(1));
        Var(i)
    }
}

impl<T: Float> Rule<T> for Mse {
    #[inline(always)]
    fn backward(self, g: &mut Buf<T>, s: &mut Sinks<'_, '_, T>) {
        let p = s.val(self.pred).data;
        let tv = s.val(self.target).data;
        let c = T::from_f64(2.0) * g.data[0] / T::from_usize(p.len().max(1));
        if let Some(gp) = s.target(self.pred) {
            for ((d, a), b) in gp.zeroed().iter_mut().zip(p).zip(tv) {
                *d += c * (*a - *b);
            }
        }
        if let Some(gt) = s.target(self.target) {
            for ((d, a), b) in gt.zeroed().iter_mut().zip(p).zip(tv) {
                *d -= c * (*a - *b);
            }
        }
    }
}

impl<T: Float> Rule<T> for Huber<T> {
    #[inline(always)]
    fn backward(self, g: &mut Buf<T>, s: &mut Sinks<'_, '_, T>) {
        let Huber {
            pred,
            target,
            delta,
        } = self;
        let p = s.val(pred).data;
        let tv = s.val(target).data;
        let c = g.data[0] / T::from_usize(p.len().max(1));
        if let Some(gp) = s.target(pred) {
            for ((d, a), b) in gp.zeroed().iter_mut().zip(p).zip(tv) {
                *d += c * (*a - *b).clamp(-delta, delta);
            }
        }
        if let Some(gt) = s.target(target) {
            for ((d, a), b) in gt.zeroed().iter_mut().zip(p).zip(tv) {
                *d -= c * (*a - *b).clamp(-delta, delta);
            }
        }
    }
}

impl<T: Float> Rule<T> for Bce {
    #[inline(always)]
    fn backward(self, g: &mut Buf<T>, s: &mut Sinks<'_, '_, T>) {
        let z = s.val(self.logits).data;
        let y = s.val(self.target).data;
        let c = g.data[0] / T::from_usize(z.len().max(1));
        // d/dz = sigmoid(z) - y; d/dy = -z.
        if let Some(gz) = s.target(self.logits) {
            for ((d, &a), &b) in gz.zeroed().iter_mut().zip(z).zip(y) {
                *d += c * (sigmoid(a) - b);
            }
        }
        if let Some(gy) = s.target(self.target) {
            for (d, &a) in gy.zeroed().iter_mut().zip(z) {
                *d -= c * a;
            }
        }
    }
}
