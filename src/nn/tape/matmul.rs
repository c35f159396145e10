//! Matrix products: `op(a) op(b)`, `op` the transpose where asked.

use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, Par};

use super::{Buf, Op, Recorder, Rule, Sinks, Var, acc_matmul, resolve};
use crate::nn::float::Float;

/// `op(a) op(b)`, `op` the transpose where the flag is set.
#[derive(Clone, Copy, Debug)]
pub(super) struct MatMul {
    a: Var,
    b: Var,
    ta: bool,
    tb: bool,
}

impl<T: Float> Recorder<'_, T> {
    /// `a b`.
    ///
    /// # Panics
    /// If the inner dimensions differ.
    #[track_caller]
    pub fn matmul(&mut self, a: Var, b: Var) -> Var {
        self.matmul_t(a, false, b, false)
    }

    /// `op(a) op(b)`, where `op` transposes when its flag is set.
    ///
    /// # Panics
    /// If the inner dimensions differ.
    #[track_caller]
    pub fn matmul_t(&mut self, a: Var, ta: bool, b: Var, tb: bool) -> Var {
        let (ar, ac) = self.shape(a);
        let (br, bc) = self.shape(b);
        let (m, k1) = if ta { (ac, ar) } else { (ar, ac) };
        let (k2, n) = if tb { (bc, br) } else { (br, bc) };
        assert_eq!(
            k1, k2,
            "matmul: inner dimensions differ ({m}x{k1} by {k2}x{n})"
        );
        let ng = self.grad_flows(a) || self.grad_flows(b);
        let i = self.push(Op::MatMul(MatMul { a, b, ta, tb }), m, n, ng);
        let (ops, values, params, out) = self.split(i);
        let av = resolve(ops, values, params, a).mat();
        let bv = resolve(ops, values, params, b).mat();
        let av = if ta { av.transpose() } else { av };
        let bv = if tb { bv.transpose() } else { bv };
        let dst = MatMut::from_column_major_slice_mut(out, m, n);
        matmul(dst, Accum::Replace, av, bv, T::ONE, Par::Seq);
        Var(i)
    }
}

impl<T: Float> Rule<T> for MatMul {
    #[inline(always)]
    fn backward(self, g: &mut Buf<T>, s: &mut Sinks<'_, '_, T>) {
        let MatMul { a, b, ta, tb } = self;
        let av = s.val(a).mat();
        let bv = s.val(b).mat();
        let gv = g.view();
        // C = A' B' with A' = op(A), B' = op(B).
        // dA' = G B'^T, so dA = G B'^T (no ta) or B' G^T (ta).
        if let Some(ga) = s.target(a) {
            let bp = if tb { bv.transpose() } else { bv };
            if ta {
                acc_matmul(ga, bp, gv.transpose());
            } else {
                acc_matmul(ga, gv, bp.transpose());
            }
        }
        // dB' = A'^T G, so dB = A'^T G (no tb) or G^T A' (tb).
        if let Some(gb) = s.target(b) {
            let ap = if ta { av.transpose() } else { av };
            if tb {
                acc_matmul(gb, gv.transpose(), ap);
            } else {
                acc_matmul(gb, ap.transpose(), gv);
            }
        }
    }
}
