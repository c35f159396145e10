//! `x[i, idx[i]]`: one column per row (Q(s, a) from the per-action outputs).

use super::{Buf, Op, Recorder, Rule, Sinks, Var, resolve};
use crate::nn::float::Float;

/// `x[i, idx[i]]`, one column per row: `n x 1`. The indices are stored on the tape.
#[derive(Clone, Copy, Debug)]
pub(super) struct Gather {
    x: Var,
}

impl<T: Float> Recorder<'_, T> {
    /// `x[i, idx[i]]` for every row `i`: picks one column per row (Q(s, a) from the
    /// per-action outputs). The result is `m x 1`.
    ///
    /// # Panics
    /// If `idx` does not have one entry per row or an entry is out of range.
    #[track_caller]
    pub fn gather(&mut self, x: Var, idx: &[usize]) -> Var {
        let (m, n) = self.shape(x);
        assert_eq!(idx.len(), m, "gather: need one index per row");
        assert!(idx.iter().all(|&k| k < n), "gather: index out of range");
        let ng = self.grad_flows(x);
        let i = self.push(Op::Gather(Gather { x }), m, 1, ng);
        let stored = &mut self.tape.indices[i];
        stored.clear();
        stored.extend_from_slice(idx);
        let (ops, values, params, out) = self.split(i);
        let xv = resolve(ops, values, params, x).data;
        for (r, (o, &k)) in out.iter_mut().zip(idx).enumerate() {
            *o = xv[r + k * m];
        }
        Var(i)
    }
}

impl<T: Float> Rule<T> for Gather {
    #[inline(always)]
    fn backward(self, g: &mut Buf<T>, s: &mut Sinks<'_, '_, T>) {
        let idx = s.indices;
        let m = g.rows;
        if let Some(gx) = s.target(self.x) {
            let d = gx.zeroed();
            for (r, (&k, v)) in idx.iter().zip(&g.data).enumerate() {
                d[r + k * m] += *v;
            }
        }
    }
}
