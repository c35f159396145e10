//! Negative log-likelihoods of a policy's outputs, as `1 x 1` nodes: the softmax
//! cross-entropy of logits against one action per row (a discrete behavior model) and
//! the Gaussian negative log-likelihood of targets under a mean and a clamped log
//! standard deviation per dimension (a density model of a box's actions).

use super::{Buf, Op, Recorder, Rule, Sinks, Var, resolve};
use crate::nn::float::Float;

/// `mean_i [logsumexp(z_i) - z_i[a_i]]`: `1 x 1`. The actions are stored on the tape.
#[derive(Clone, Copy, Debug)]
pub(super) struct SoftmaxXent {
    logits: Var,
}

/// `mean_i sum_j [(y_ij - m_ij)^2 / (2 s_ij^2) + ln s_ij + ln(2 pi) / 2]` with
/// `[m | ln s] = out` (`ln s` clamped to `[min, max]`): `1 x 1`.
#[derive(Clone, Copy, Debug)]
pub(super) struct GaussianNll<T> {
    out: Var,
    target: Var,
    min: T,
    max: T,
}

/// Row `r` of the column-major `m x k` logits `z`: its largest logit and `sum_j
/// e^(z_j - top)` (at least 1).
fn row_scale<T: Float>(z: &[T], (r, m, k): (usize, usize, usize)) -> (T, T) {
    let top = (0..k).fold(-T::INFINITY, |a, j| a.max(z[r + j * m]));
    let total = (0..k).map(|j| (z[r + j * m] - top).exp()).sum();
    (top, total)
}

impl<T: Float> Recorder<'_, T> {
    /// The mean softmax cross-entropy of `logits` (`m x k`) against `actions` (one per
    /// row): `-mean_i ln softmax(z_i)[a_i]`, computed without overflow, as a `1 x 1`
    /// node.
    ///
    /// # Panics
    /// If `actions` does not have one entry per row or an entry is out of range.
    #[track_caller]
    pub fn softmax_xent(&mut self, logits: Var, actions: &[usize]) -> Var {
        let (m, k) = self.shape(logits);
        assert_eq!(actions.len(), m, "softmax_xent: need one action per row");
        assert!(
            actions.iter().all(|&a| a < k),
            "softmax_xent: action out of range"
        );
        let ng = self.grad_flows(logits);
        let i = self.push(Op::SoftmaxXent(SoftmaxXent { logits }), 1, 1, ng);
        let stored = &mut self.tape.indices[i];
        stored.clear();
        stored.extend_from_slice(actions);
        let (ops, values, params, out) = self.split(i);
        let z = resolve(ops, values, params, logits).data;
        let mut total = T::ZERO;
        for (r, &a) in actions.iter().enumerate() {
            // logsumexp = top + ln(sum), the sum at least 1 so ln_1p(sum - 1) is accurate.
            let (top, sum) = row_scale(z, (r, m, k));
            total += top + (sum - T::ONE).ln_1p() - z[r + a * m];
        }
        out[0] = total / T::from_usize(m.max(1));
        Var(i)
    }

    /// The mean Gaussian negative log-likelihood of `target` (`m x k`) under `out` (`m x
    /// 2k`: the means, then the log standard deviations, each clamped to `[min, max]`),
    /// summed over the `k` dimensions, as a `1 x 1` node.
    ///
    /// # Panics
    /// If the shapes do not fit or `min > max`.
    #[track_caller]
    pub fn gaussian_nll(&mut self, out: Var, target: Var, (min, max): (T, T)) -> Var {
        let (m, k2) = self.shape(out);
        assert_eq!(
            (m, k2),
            (self.shape(target).0, 2 * self.shape(target).1),
            "gaussian_nll: shapes"
        );
        assert!(min <= max, "gaussian_nll: min > max");
        let ng = self.grad_flows(out) || self.grad_flows(target);
        let op = GaussianNll {
            out,
            target,
            min,
            max,
        };
        let i = self.push(Op::GaussianNll(op), 1, 1, ng);
        let (ops, values, params, dst) = self.split(i);
        let o = resolve(ops, values, params, out).data;
        let y = resolve(ops, values, params, target).data;
        let k = k2 / 2;
        let half_ln_2pi = T::from_f64(0.5 * (2.0 * std::f64::consts::PI).ln());
        let half = T::from_f64(0.5);
        let mut total = T::ZERO;
        for j in 0..k {
            for r in 0..m {
                let ls = o[r + (k + j) * m].clamp(min, max);
                let z = (y[r + j * m] - o[r + j * m]) / ls.exp();
                total += half * z * z + ls + half_ln_2pi;
            }
        }
        dst[0] = total / T::from_usize(m.max(1));
        Var(i)
    }
}

impl<T: Float> Rule<T> for SoftmaxXent {
    #[inline(always)]
    fn backward(self, g: &mut Buf<T>, s: &mut Sinks<'_, '_, T>) {
        let actions = s.indices;
        let z = s.val(self.logits);
        let (m, k, zd) = (z.rows, z.cols, z.data);
        let c = g.data[0] / T::from_usize(m.max(1));
        // d/dz_ij = (softmax(z_i)_j - [j = a_i]) / m.
        if let Some(gz) = s.target(self.logits) {
            let d = gz.zeroed();
            for (r, &a) in actions.iter().enumerate() {
                let (top, sum) = row_scale(zd, (r, m, k));
                for j in 0..k {
                    let p = (zd[r + j * m] - top).exp() / sum;
                    let onehot = if j == a { T::ONE } else { T::ZERO };
                    d[r + j * m] += c * (p - onehot);
                }
            }
        }
    }
}

impl<T: Float> Rule<T> for GaussianNll<T> {
    #[inline(always)]
    fn backward(self, g: &mut Buf<T>, s: &mut Sinks<'_, '_, T>) {
        let o = s.val(self.out);
        let (m, k, od) = (o.rows, o.cols / 2, o.data);
        let y = s.val(self.target).data;
        let c = g.data[0] / T::from_usize(m.max(1));
        // Per entry, with z = (y - mean) / s: d/dmean = -z / s, d/dy = z / s, d/d ln s =
        // 1 - z^2 (0 where the clamp holds ln s).
        let at = |e: usize| {
            let raw = od[m * k + e];
            let sd = raw.clamp(self.min, self.max).exp();
            let z = (y[e] - od[e]) / sd;
            let inside = raw > self.min && raw < self.max;
            (z / sd, if inside { T::ONE - z * z } else { T::ZERO })
        };
        if let Some(go) = s.target(self.out) {
            let d = go.zeroed();
            for e in 0..m * k {
                let (dz, dls) = at(e);
                d[e] -= c * dz;
                d[m * k + e] += c * dls;
            }
        }
        if let Some(gy) = s.target(self.target) {
            for (e, d) in gy.zeroed().iter_mut().enumerate() {
                *d += c * at(e).0;
            }
        }
    }
}
