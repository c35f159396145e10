//! Affine layers: a bias row added to every row, and the fused `[relu](skip + x w + b)`
//! of the networks' layers.

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatMut, Par};

use super::{Buf, Op, Recorder, Rule, Sinks, Var, View, acc_matmul, resolve};
use crate::nn::float::Float;
use crate::nn::simd::widest;

/// `x + b` with the `1 x n` row `b` added to every row of `x`.
#[derive(Clone, Copy, Debug)]
pub(super) struct AddBias {
    x: Var,
    b: Var,
}

/// `x w + b`, `relu(x w + b)`, or `relu(skip + x w + b)` (the output half of a residual
/// block), in one pass.
#[derive(Clone, Copy, Debug)]
pub(super) struct Affine {
    x: Var,
    w: Var,
    b: Var,
    skip: Option<Var>,
    relu: bool,
}

impl<T: Float> Recorder<'_, T> {
    /// `x + b`, the `1 x n` row `b` added to every row of the `m x n` matrix `x`.
    ///
    /// # Panics
    /// If `b` is not a row of `x`'s width.
    #[track_caller]
    pub fn add_bias(&mut self, x: Var, b: Var) -> Var {
        let (m, n) = self.shape(x);
        assert_eq!(self.shape(b), (1, n), "add_bias: bias must be 1x{n}");
        let ng = self.grad_flows(x) || self.grad_flows(b);
        let i = self.push(Op::AddBias(AddBias { x, b }), m, n, ng);
        let (ops, values, params, out) = self.split(i);
        let xv = resolve(ops, values, params, x).data;
        let bv = resolve(ops, values, params, b).data;
        for (j, &bj) in bv.iter().enumerate() {
            let col = &xv[j * m..(j + 1) * m];
            for (o, &xi) in out[j * m..(j + 1) * m].iter_mut().zip(col) {
                *o = xi + bj;
            }
        }
        Var(i)
    }

    /// `x w + b`: an affine layer in one op (the bias row fills the output, then the
    /// product accumulates into it).
    ///
    /// # Panics
    /// If the shapes do not chain.
    #[track_caller]
    pub fn affine(&mut self, x: Var, w: Var, b: Var) -> Var {
        self.fused_affine(None, x, w, b, false)
    }

    /// `relu(x w + b)`: an affine layer and its activation in one op.
    ///
    /// # Panics
    /// If the shapes do not chain.
    #[track_caller]
    pub fn affine_relu(&mut self, x: Var, w: Var, b: Var) -> Var {
        self.fused_affine(None, x, w, b, true)
    }

    /// `relu(skip + x w + b)`: the output half of a residual block in one op.
    ///
    /// # Panics
    /// If the shapes do not chain or `skip` is not the output's shape.
    #[track_caller]
    pub fn residual_relu(&mut self, skip: Var, x: Var, w: Var, b: Var) -> Var {
        self.fused_affine(Some(skip), x, w, b, true)
    }

    #[track_caller]
    fn fused_affine(&mut self, skip: Option<Var>, x: Var, w: Var, b: Var, relu: bool) -> Var {
        let op = Affine {
            x,
            w,
            b,
            skip,
            relu,
        };
        let i = self.push_affine(op);
        // The bias and ReLU passes in wide vectors (the same bits; see `simd`).
        widest::<T, _>(
            #[inline(always)]
            || self.affine_loops(i, op),
        );
        Var(i)
    }

    /// Checks the shapes of `op` and pushes its node.
    #[track_caller]
    fn push_affine(&mut self, op: Affine) -> usize {
        let Affine { x, w, b, skip, .. } = op;
        let (m, k) = self.shape(x);
        let (k2, n) = self.shape(w);
        assert_eq!(k, k2, "affine: input width {k} but weight is {k2}x{n}");
        assert_eq!(self.shape(b), (1, n), "affine: bias must be 1x{n}");
        if let Some(sk) = skip {
            assert_eq!(
                self.shape(sk),
                (m, n),
                "residual_relu: skip must be {m}x{n}"
            );
        }
        let ng = self.grad_flows(x)
            || self.grad_flows(w)
            || self.grad_flows(b)
            || skip.is_some_and(|sk| self.grad_flows(sk));
        self.push(Op::Affine(op), m, n, ng)
    }

    /// Node `i`'s value: the bias row (plus `skip`), the product, then the ReLU.
    #[inline(always)]
    fn affine_loops(&mut self, i: usize, op: Affine) {
        let Affine {
            x,
            w,
            b,
            skip,
            relu,
        } = op;
        let (m, n) = (self.shape(x).0, self.shape(w).1);
        let (ops, values, params, out) = self.split(i);
        let bv = resolve(ops, values, params, b).data;
        match skip {
            Some(sk) => {
                let sv = resolve(ops, values, params, sk).data;
                for (j, &bj) in bv.iter().enumerate() {
                    let col = &sv[j * m..(j + 1) * m];
                    for (o, &s) in out[j * m..(j + 1) * m].iter_mut().zip(col) {
                        *o = s + bj;
                    }
                }
            }
            None => {
                for (j, &bj) in bv.iter().enumerate() {
                    out[j * m..(j + 1) * m].fill(bj);
                }
            }
        }
        let xv = resolve(ops, values, params, x).mat();
        let wv = resolve(ops, values, params, w).mat();
        let dst = MatMut::from_column_major_slice_mut(out, m, n);
        matmul(dst, Accum::Add, xv, wv, T::ONE, Par::Seq);
        if relu {
            for o in out.iter_mut() {
                *o = o.max(T::ZERO);
            }
        }
    }
}

impl<T: Float> Rule<T> for AddBias {
    #[inline(always)]
    fn backward(self, g: &mut Buf<T>, s: &mut Sinks<'_, '_, T>) {
        let gs = &g.data;
        let m = g.rows;
        if let Some(gx) = s.target(self.x) {
            for (d, v) in gx.zeroed().iter_mut().zip(gs) {
                *d += *v;
            }
        }
        if let Some(gb) = s.target(self.b) {
            for (j, d) in gb.zeroed().iter_mut().enumerate() {
                *d += gs[j * m..(j + 1) * m].iter().sum::<T>();
            }
        }
    }
}

impl<T: Float> Rule<T> for Affine {
    #[inline(always)]
    fn backward(self, g: &mut Buf<T>, s: &mut Sinks<'_, '_, T>) {
        let Affine {
            x,
            w,
            b,
            skip,
            relu,
        } = self;
        if relu {
            // Through the ReLU, in place: nothing reads this node's gradient after its
            // own backward rule. A select rather than a branch, so the loop vectorizes
            // (same values: zero where the output is <= 0, else kept).
            for (d, &o) in g.data.iter_mut().zip(s.out) {
                *d = if o <= T::ZERO { T::ZERO } else { *d };
            }
        }
        let gv = g.view();
        let m = g.rows;
        if let Some(sk) = skip
            && let Some(gs) = s.target(sk)
        {
            for (d, v) in gs.zeroed().iter_mut().zip(&g.data) {
                *d += *v;
            }
        }
        let (xv, wv) = (s.val(x).mat(), s.val(w).mat());
        if let Some(gw) = s.target(w) {
            acc_matmul(gw, xv.transpose(), gv);
        }
        if let Some(gb) = s.target(b) {
            for (j, d) in gb.zeroed().iter_mut().enumerate() {
                *d += g.data[j * m..(j + 1) * m].iter().sum::<T>();
            }
        }
        if let Some(gx) = s.target(x) {
            acc_matmul(gx, gv, wv.transpose());
        }
    }

    /// The fused ReLU keeps only its output, so its input `skip + x w + b` is
    /// recomputed here.
    fn relu_margin<'v>(self, val: &dyn Fn(Var) -> View<'v, T>) -> T {
        if !self.relu {
            return T::INFINITY;
        }
        let (xv, wv, bv) = (val(self.x).mat(), val(self.w).mat(), val(self.b).data);
        let mut z = Mat::<T>::zeros(xv.nrows(), wv.ncols());
        matmul(z.as_mut(), Accum::Replace, xv, wv, T::ONE, Par::Seq);
        let skip = self.skip.map(|sk| val(sk).mat());
        let mut margin = T::INFINITY;
        for j in 0..z.ncols() {
            for i in 0..z.nrows() {
                let pre = z[(i, j)] + bv[j] + skip.map_or(T::ZERO, |s| s[(i, j)]);
                margin = margin.min(pre.abs());
            }
        }
        margin
    }
}
