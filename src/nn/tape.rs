//! Reverse-mode automatic differentiation on an index arena of faer matrices.
//!
//! A [`Tape`] records operations as they are applied (values are computed eagerly) into
//! an arena of nodes addressed by index. [`Tape::record`] starts a recording: it rewinds
//! the arena but keeps every node's value and gradient buffer, so recording the same
//! sequence of operations again (one training step after another) allocates nothing.
//! [`Recorder::backward`] walks the nodes in reverse with one `match` over the ops; each
//! op reads only the values it needs (ReLU reads its output, matmul its two operands).
//!
//! Parameters are never copied onto the tape: a [`Recorder`] borrows the [`Params`] and
//! its parameter nodes refer to them by [`ParamId`]; gradients of parameters are written
//! to a caller-owned [`Params`] of the same layout.
//!
//! Matrices are batches of rows (`batch x features`), stored column-major. All matrix
//! products run single-threaded (`Par::Seq`): at these sizes the global rayon pool is
//! several times slower, and parallelism belongs one level up (ensemble members).
//!
//! ```
//! use faer::mat;
//! use ssw::nn::{ParamLayout, Params, Tape};
//!
//! let mut layout = ParamLayout::new();
//! let w = layout.push(2, 1);
//! let mut params = Params::zeros(layout);
//! params.slice_mut(w).copy_from_slice(&[1.0, -2.0]);
//! let mut grads = params.zeros_like();
//!
//! let mut tape = Tape::new();
//! let mut rec = tape.record(&params);
//! let x = rec.input(mat![[3.0, 4.0]].as_ref());
//! let wv = rec.param(w);
//! let y = rec.matmul(x, wv); // 3 - 8 = -5
//! let loss = rec.sum(y);
//! assert_eq!(rec.value(loss)[(0, 0)], -5.0);
//! rec.backward(loss, &mut grads);
//! assert_eq!(grads.slice(w), &[3.0, 4.0]);
//! ```

use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, MatMut, MatRef, Par};

use super::float::Float;
use super::params::{ParamId, Params};
use super::simd::widest;

/// A node of a recording: the result of one operation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Var(usize);

#[derive(Clone, Copy, Debug)]
enum Op<T> {
    /// Data copied onto the tape; no gradient.
    Input,
    /// A parameter tensor, read from the borrowed [`Params`].
    Param(ParamId),
    /// `op(a) op(b)`, `op` the transpose where the flag is set.
    MatMul { a: Var, b: Var, ta: bool, tb: bool },
    /// `x + b` with the `1 x n` row `b` added to every row of `x`.
    AddBias { x: Var, b: Var },
    /// `x w + b` in one pass (fused matmul and bias add).
    Affine { x: Var, w: Var, b: Var },
    /// `relu(x w + b)` in one pass.
    AffineRelu { x: Var, w: Var, b: Var },
    /// `relu(skip + x w + b)`: the output half of a residual block, in one pass.
    ResidualRelu { skip: Var, x: Var, w: Var, b: Var },
    /// `a + b` elementwise.
    Add { a: Var, b: Var },
    /// `max(x, 0)` elementwise.
    Relu { x: Var },
    /// `x[i, idx[i]]`, one column per row: `n x 1`.
    Gather { x: Var },
    /// `mean((pred - target)^2)` over all entries: `1 x 1`.
    Mse { pred: Var, target: Var },
    /// Mean Huber loss of `pred - target` with threshold `delta`: `1 x 1`.
    Huber { pred: Var, target: Var, delta: T },
    /// Sum of all entries: `1 x 1`.
    Sum { x: Var },
    /// Mean of all entries: `1 x 1`.
    Mean { x: Var },
    /// `c * x`.
    Scale { x: Var, c: T },
}

/// A reusable buffer holding one matrix, column-major, without padding.
#[derive(Clone, Debug, Default)]
struct Buf<T> {
    data: Vec<T>,
    rows: usize,
    cols: usize,
}

impl<T: Float> Buf<T> {
    /// Sets the shape; keeps the allocation when it is large enough.
    fn reshape(&mut self, rows: usize, cols: usize) {
        self.rows = rows;
        self.cols = cols;
        self.data.resize(rows * cols, T::ZERO);
    }

    fn view(&self) -> MatRef<'_, T> {
        MatRef::from_column_major_slice(&self.data, self.rows, self.cols)
    }

    fn view_mut(&mut self) -> MatMut<'_, T> {
        MatMut::from_column_major_slice_mut(&mut self.data, self.rows, self.cols)
    }
}

/// An arena of recorded operations whose buffers are reused from one recording to the
/// next. See the [module documentation](self).
#[derive(Debug, Default)]
pub struct Tape<T: Float = f64> {
    ops: Vec<Op<T>>,
    values: Vec<Buf<T>>,
    grads: Vec<Buf<T>>,
    needs_grad: Vec<bool>,
    indices: Vec<Vec<usize>>,
    fresh: Vec<bool>,
    param_fresh: Vec<bool>,
    len: usize,
}

impl<T: Float> Tape<T> {
    /// An empty tape.
    pub fn new() -> Self {
        Self::default()
    }

    /// Starts a recording that can be differentiated, reading parameters from `params`.
    /// Everything recorded before is discarded (its buffers are kept for reuse).
    pub fn record<'a>(&'a mut self, params: &'a Params<T>) -> Recorder<'a, T> {
        self.len = 0;
        Recorder {
            tape: self,
            params,
            grad_enabled: true,
        }
    }

    /// Starts a forward-only recording: no gradient buffers are sized and
    /// [`Recorder::backward`] must not be called.
    pub fn record_inference<'a>(&'a mut self, params: &'a Params<T>) -> Recorder<'a, T> {
        self.len = 0;
        Recorder {
            tape: self,
            params,
            grad_enabled: false,
        }
    }

    /// Number of nodes in the current recording.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether the current recording is empty.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The value of a non-parameter node of the last recording.
    ///
    /// # Panics
    /// If `v` is a parameter node (its value lives in the [`Params`]) or is not part of
    /// the last recording.
    pub fn value(&self, v: Var) -> MatRef<'_, T> {
        assert!(v.0 < self.len, "Tape::value: node not in this recording");
        assert!(
            !matches!(self.ops[v.0], Op::Param(_)),
            "Tape::value: parameter nodes have no tape value"
        );
        self.values[v.0].view()
    }
}

/// A borrowed, contiguous column-major matrix.
#[derive(Clone, Copy)]
struct View<'b, T> {
    data: &'b [T],
    rows: usize,
    cols: usize,
}

impl<'b, T: Float> View<'b, T> {
    fn mat(self) -> MatRef<'b, T> {
        MatRef::from_column_major_slice(self.data, self.rows, self.cols)
    }
}

/// A gradient buffer to accumulate into. `fresh` means nothing has been written to it
/// in this backward pass yet (its contents are stale): the first contribution
/// overwrites instead of adding, which saves zeroing every buffer up front.
struct ViewMut<'b, T> {
    data: &'b mut [T],
    rows: usize,
    cols: usize,
    fresh: bool,
}

impl<'b, T: Float> ViewMut<'b, T> {
    /// How a matrix product contributes: overwrite a fresh buffer, else add.
    fn accum(&self) -> Accum {
        if self.fresh {
            Accum::Replace
        } else {
            Accum::Add
        }
    }

    fn mat(self) -> MatMut<'b, T> {
        MatMut::from_column_major_slice_mut(self.data, self.rows, self.cols)
    }

    /// The buffer ready for `+=` accumulation (zeroed first if fresh).
    fn zeroed(self) -> &'b mut [T] {
        if self.fresh {
            self.data.fill(T::ZERO);
        }
        self.data
    }
}

/// Resolves the value of node `v`: from the tape, or from the parameters.
fn resolve<'b, T: Float>(
    ops: &[Op<T>],
    values: &'b [Buf<T>],
    params: &'b Params<T>,
    v: Var,
) -> View<'b, T> {
    match ops[v.0] {
        Op::Param(id) => {
            let (rows, cols) = params.layout().shape(id);
            View {
                data: params.slice(id),
                rows,
                cols,
            }
        }
        _ => {
            let b = &values[v.0];
            View {
                data: &b.data,
                rows: b.rows,
                cols: b.cols,
            }
        }
    }
}

/// `dst (+)= lhs rhs`: overwrites a fresh gradient buffer, adds to a written one.
fn acc_matmul<T: Float>(dst: ViewMut<'_, T>, lhs: MatRef<'_, T>, rhs: MatRef<'_, T>) {
    let beta = dst.accum();
    matmul(dst.mat(), beta, lhs, rhs, T::ONE, Par::Seq);
}

/// Where gradients accumulate during a backward pass, with their freshness flags.
struct GradSinks<'b, T: Float> {
    ops: &'b [Op<T>],
    needs_grad: &'b [bool],
    node_fresh: &'b mut [bool],
    param_fresh: &'b mut [bool],
    param_grads: &'b mut Params<T>,
}

impl<T: Float> GradSinks<'_, T> {
    /// The buffer for node `v`'s gradient (among `node_grads`, the nodes below the one
    /// being differentiated), if it needs one; marks it written.
    fn target<'c>(&'c mut self, node_grads: &'c mut [Buf<T>], v: Var) -> Option<ViewMut<'c, T>> {
        match self.ops[v.0] {
            Op::Param(id) => {
                let fresh = std::mem::replace(&mut self.param_fresh[id.0], false);
                let (rows, cols) = self.param_grads.layout().shape(id);
                Some(ViewMut {
                    data: self.param_grads.slice_mut(id),
                    rows,
                    cols,
                    fresh,
                })
            }
            _ if self.needs_grad[v.0] => {
                let fresh = std::mem::replace(&mut self.node_fresh[v.0], false);
                let b = &mut node_grads[v.0];
                Some(ViewMut {
                    data: &mut b.data,
                    rows: b.rows,
                    cols: b.cols,
                    fresh,
                })
            }
            _ => None,
        }
    }
}

/// A node's view of the arena while its value is computed: every op, the values of the
/// nodes before it, the parameters, and its own output buffer.
type Split<'r, T> = (&'r [Op<T>], &'r [Buf<T>], &'r Params<T>, &'r mut [T]);

/// A recording in progress on a [`Tape`], reading parameters from a borrowed [`Params`].
///
/// Shape mismatches between operands are programming errors in the network wiring and
/// panic with a message naming the op; data entering the tape is validated by callers.
#[derive(Debug)]
pub struct Recorder<'a, T: Float = f64> {
    tape: &'a mut Tape<T>,
    params: &'a Params<T>,
    grad_enabled: bool,
}

impl<'a, T: Float> Recorder<'a, T> {
    /// Appends a node with the given op and output shape, reusing old buffers.
    fn push(&mut self, op: Op<T>, rows: usize, cols: usize, needs_grad: bool) -> usize {
        let t = &mut *self.tape;
        let i = t.len;
        if i == t.ops.len() {
            t.ops.push(op);
            t.values.push(Buf::default());
            t.grads.push(Buf::default());
            t.needs_grad.push(false);
            t.indices.push(Vec::new());
            t.fresh.push(true);
        }
        t.ops[i] = op;
        let needs_grad = needs_grad && self.grad_enabled;
        t.needs_grad[i] = needs_grad;
        if !matches!(op, Op::Param(_)) {
            t.values[i].reshape(rows, cols);
            if needs_grad {
                t.grads[i].reshape(rows, cols);
            }
        }
        t.len += 1;
        i
    }

    fn shape(&self, v: Var) -> (usize, usize) {
        match self.tape.ops[v.0] {
            Op::Param(id) => self.params.layout().shape(id),
            _ => (self.tape.values[v.0].rows, self.tape.values[v.0].cols),
        }
    }

    fn grad_flows(&self, v: Var) -> bool {
        self.tape.needs_grad[v.0]
    }

    /// Splits the arena into (earlier values, parameters, this node's output buffer).
    fn split(&mut self, i: usize) -> Split<'_, T> {
        let (before, rest) = self.tape.values.split_at_mut(i);
        (&self.tape.ops, before, self.params, &mut rest[0].data)
    }

    /// The value of any node of this recording (parameters included).
    pub fn value(&self, v: Var) -> MatRef<'_, T> {
        resolve(&self.tape.ops, &self.tape.values, self.params, v).mat()
    }

    /// The gradient of a non-parameter node after [`backward`](Self::backward), or `None`
    /// if no gradient flows to it.
    pub fn grad(&self, v: Var) -> Option<MatRef<'_, T>> {
        match self.tape.ops[v.0] {
            Op::Param(_) => None,
            _ if self.tape.needs_grad[v.0] => Some(self.tape.grads[v.0].view()),
            _ => None,
        }
    }

    /// Copies `m` onto the tape as data (no gradient flows to it).
    pub fn input(&mut self, m: MatRef<'_, T>) -> Var {
        self.input_with(m.nrows(), m.ncols(), |mut dst| dst.copy_from(m))
    }

    /// Puts a `rows x cols` data matrix on the tape, filled in place by `fill` (which
    /// receives a zeroed-or-stale buffer it must overwrite completely).
    pub fn input_with(
        &mut self,
        rows: usize,
        cols: usize,
        fill: impl FnOnce(MatMut<'_, T>),
    ) -> Var {
        let i = self.push(Op::Input, rows, cols, false);
        fill(self.tape.values[i].view_mut());
        Var(i)
    }

    /// The parameter tensor `id` (weights `in x out`, biases `1 x out`).
    pub fn param(&mut self, id: ParamId) -> Var {
        Var(self.push(Op::Param(id), 0, 0, true))
    }

    /// `a b`.
    pub fn matmul(&mut self, a: Var, b: Var) -> Var {
        self.matmul_t(a, false, b, false)
    }

    /// `op(a) op(b)`, where `op` transposes when its flag is set.
    ///
    /// # Panics
    /// If the inner dimensions differ.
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
        let i = self.push(Op::MatMul { a, b, ta, tb }, m, n, ng);
        let (ops, values, params, out) = self.split(i);
        let av = resolve(ops, values, params, a).mat();
        let bv = resolve(ops, values, params, b).mat();
        let av = if ta { av.transpose() } else { av };
        let bv = if tb { bv.transpose() } else { bv };
        let dst = MatMut::from_column_major_slice_mut(out, m, n);
        matmul(dst, Accum::Replace, av, bv, T::ONE, Par::Seq);
        Var(i)
    }

    /// `x + b`, the `1 x n` row `b` added to every row of the `m x n` matrix `x`.
    ///
    /// # Panics
    /// If `b` is not a row of `x`'s width.
    pub fn add_bias(&mut self, x: Var, b: Var) -> Var {
        let (m, n) = self.shape(x);
        assert_eq!(self.shape(b), (1, n), "add_bias: bias must be 1x{n}");
        let ng = self.grad_flows(x) || self.grad_flows(b);
        let i = self.push(Op::AddBias { x, b }, m, n, ng);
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
    pub fn affine(&mut self, x: Var, w: Var, b: Var) -> Var {
        self.fused_affine(None, x, w, b, false)
    }

    /// `relu(x w + b)`: an affine layer and its activation in one op.
    ///
    /// # Panics
    /// If the shapes do not chain.
    pub fn affine_relu(&mut self, x: Var, w: Var, b: Var) -> Var {
        self.fused_affine(None, x, w, b, true)
    }

    /// `relu(skip + x w + b)`: the output half of a residual block in one op.
    ///
    /// # Panics
    /// If the shapes do not chain or `skip` is not the output's shape.
    pub fn residual_relu(&mut self, skip: Var, x: Var, w: Var, b: Var) -> Var {
        self.fused_affine(Some(skip), x, w, b, true)
    }

    fn fused_affine(&mut self, skip: Option<Var>, x: Var, w: Var, b: Var, relu: bool) -> Var {
        // The bias and ReLU passes in wide vectors (the same bits; see `simd`).
        widest::<T, _>(
            #[inline(always)]
            || self.fused_affine_loops(skip, x, w, b, relu),
        )
    }

    #[inline(always)]
    fn fused_affine_loops(&mut self, skip: Option<Var>, x: Var, w: Var, b: Var, relu: bool) -> Var {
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
        let op = match (skip, relu) {
            (Some(skip), _) => Op::ResidualRelu { skip, x, w, b },
            (None, true) => Op::AffineRelu { x, w, b },
            (None, false) => Op::Affine { x, w, b },
        };
        let i = self.push(op, m, n, ng);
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
        Var(i)
    }

    /// `a + b`, elementwise (residual connections).
    ///
    /// # Panics
    /// If the shapes differ.
    pub fn add(&mut self, a: Var, b: Var) -> Var {
        let (m, n) = self.shape(a);
        assert_eq!(self.shape(b), (m, n), "add: shapes differ");
        let ng = self.grad_flows(a) || self.grad_flows(b);
        let i = self.push(Op::Add { a, b }, m, n, ng);
        let (ops, values, params, out) = self.split(i);
        let av = resolve(ops, values, params, a).data;
        let bv = resolve(ops, values, params, b).data;
        for ((o, &x), &y) in out.iter_mut().zip(av).zip(bv) {
            *o = x + y;
        }
        Var(i)
    }

    /// `max(x, 0)`, elementwise.
    pub fn relu(&mut self, x: Var) -> Var {
        let (m, n) = self.shape(x);
        let ng = self.grad_flows(x);
        let i = self.push(Op::Relu { x }, m, n, ng);
        let (ops, values, params, out) = self.split(i);
        let xv = resolve(ops, values, params, x).data;
        for (o, &v) in out.iter_mut().zip(xv) {
            *o = v.max(T::ZERO);
        }
        Var(i)
    }

    /// `x[i, idx[i]]` for every row `i`: picks one column per row (Q(s, a) from the
    /// per-action outputs). The result is `m x 1`.
    ///
    /// # Panics
    /// If `idx` does not have one entry per row or an entry is out of range.
    pub fn gather(&mut self, x: Var, idx: &[usize]) -> Var {
        let (m, n) = self.shape(x);
        assert_eq!(idx.len(), m, "gather: need one index per row");
        assert!(idx.iter().all(|&k| k < n), "gather: index out of range");
        let ng = self.grad_flows(x);
        let i = self.push(Op::Gather { x }, m, 1, ng);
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

    /// `mean((pred - target)^2)` over all entries, as a `1 x 1` node.
    ///
    /// # Panics
    /// If the shapes differ.
    pub fn mse(&mut self, pred: Var, target: Var) -> Var {
        assert_eq!(self.shape(pred), self.shape(target), "mse: shapes differ");
        let ng = self.grad_flows(pred) || self.grad_flows(target);
        let i = self.push(Op::Mse { pred, target }, 1, 1, ng);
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
    pub fn huber(&mut self, pred: Var, target: Var, delta: T) -> Var {
        assert_eq!(self.shape(pred), self.shape(target), "huber: shapes differ");
        assert!(delta > T::ZERO, "huber: delta must be positive");
        let ng = self.grad_flows(pred) || self.grad_flows(target);
        let i = self.push(
            Op::Huber {
                pred,
                target,
                delta,
            },
            1,
            1,
            ng,
        );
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

    /// Sum of all entries, as a `1 x 1` node.
    pub fn sum(&mut self, x: Var) -> Var {
        let ng = self.grad_flows(x);
        let i = self.push(Op::Sum { x }, 1, 1, ng);
        let (ops, values, params, out) = self.split(i);
        out[0] = resolve(ops, values, params, x).data.iter().sum();
        Var(i)
    }

    /// Mean of all entries, as a `1 x 1` node.
    pub fn mean(&mut self, x: Var) -> Var {
        let ng = self.grad_flows(x);
        let i = self.push(Op::Mean { x }, 1, 1, ng);
        let (ops, values, params, out) = self.split(i);
        let v = resolve(ops, values, params, x).data;
        out[0] = v.iter().sum::<T>() / T::from_usize(v.len().max(1));
        Var(i)
    }

    /// `c * x`.
    pub fn scale(&mut self, x: Var, c: T) -> Var {
        let (m, n) = self.shape(x);
        let ng = self.grad_flows(x);
        let i = self.push(Op::Scale { x, c }, m, n, ng);
        let (ops, values, params, out) = self.split(i);
        let v = resolve(ops, values, params, x).data;
        for (o, &xv) in out.iter_mut().zip(v) {
            *o = c * xv;
        }
        Var(i)
    }

    /// The smallest `|input|` over every ReLU of this recording (`inf` if none): how far
    /// the recording is from a kink, for finite-difference checks. Fused ReLUs
    /// ([`affine_relu`](Self::affine_relu), [`residual_relu`](Self::residual_relu)) keep
    /// only their outputs, so their inputs `skip + x w + b` are recomputed here.
    pub fn relu_margin(&self) -> T {
        let t = &*self.tape;
        let val = |v: Var| resolve(&t.ops, &t.values, self.params, v);
        let mut margin = T::INFINITY;
        for op in &t.ops[..t.len] {
            match *op {
                Op::Relu { x } => {
                    for v in val(x).data {
                        margin = margin.min(v.abs());
                    }
                }
                Op::AffineRelu { x, w, b } | Op::ResidualRelu { x, w, b, .. } => {
                    let (xv, wv, bv) = (val(x).mat(), val(w).mat(), val(b).data);
                    let mut z = Mat::<T>::zeros(xv.nrows(), wv.ncols());
                    matmul(z.as_mut(), Accum::Replace, xv, wv, T::ONE, Par::Seq);
                    let skip = match *op {
                        Op::ResidualRelu { skip, .. } => Some(val(skip).mat()),
                        _ => None,
                    };
                    for j in 0..z.ncols() {
                        for i in 0..z.nrows() {
                            let pre = z[(i, j)] + bv[j] + skip.map_or(T::ZERO, |s| s[(i, j)]);
                            margin = margin.min(pre.abs());
                        }
                    }
                }
                _ => {}
            }
        }
        margin
    }

    /// Back-propagates from the `1 x 1` node `loss`, overwriting `param_grads` (same
    /// layout as the recording's parameters) with d loss / d parameter (zero for
    /// parameters the loss does not depend on).
    ///
    /// # Panics
    /// If `loss` is not `1 x 1`, the recording is forward-only, or `param_grads` has
    /// another layout.
    pub fn backward(&mut self, loss: Var, param_grads: &mut Params<T>) {
        // The elementwise rules in wide vectors (the same bits; see `simd`).
        widest::<T, _>(
            #[inline(always)]
            || self.backward_rules(loss, param_grads),
        );
    }

    #[inline(always)]
    fn backward_rules(&mut self, loss: Var, param_grads: &mut Params<T>) {
        assert!(self.grad_enabled, "backward on a forward-only recording");
        assert_eq!(self.shape(loss), (1, 1), "backward: loss must be 1x1");
        assert_eq!(
            param_grads.layout(),
            self.params.layout(),
            "backward: gradient layout differs from the parameters'"
        );
        let t = &mut *self.tape;
        let len = t.len;
        for i in 0..len {
            t.fresh[i] = true;
        }
        t.param_fresh.clear();
        t.param_fresh.resize(param_grads.layout().len(), true);
        let params = self.params;
        let ops = &t.ops[..];
        let values = &t.values[..];
        let indices = &t.indices[..];
        let mut sinks = GradSinks {
            ops,
            needs_grad: &t.needs_grad[..],
            node_fresh: &mut t.fresh[..],
            param_fresh: &mut t.param_fresh[..],
            param_grads,
        };
        if sinks.needs_grad[loss.0] {
            t.grads[loss.0].data[0] = T::ONE;
            sinks.node_fresh[loss.0] = false;
        }
        let val = |v: Var| resolve(ops, values, params, v);
        for i in (0..len).rev() {
            if !sinks.needs_grad[i] || matches!(ops[i], Op::Param(_)) {
                continue;
            }
            let (lower, upper) = t.grads.split_at_mut(i);
            let g = &mut upper[0];
            if sinks.node_fresh[i] {
                // Nothing flowed into this node (it is not on a path to the loss).
                g.data.fill(T::ZERO);
                sinks.node_fresh[i] = false;
                continue;
            }
            match ops[i] {
                Op::Input | Op::Param(_) => {}
                Op::MatMul { a, b, ta, tb } => {
                    let av = val(a).mat();
                    let bv = val(b).mat();
                    let gv = g.view();
                    // C = A' B' with A' = op(A), B' = op(B).
                    // dA' = G B'^T, so dA = G B'^T (no ta) or B' G^T (ta).
                    if let Some(ga) = sinks.target(lower, a) {
                        let bp = if tb { bv.transpose() } else { bv };
                        if ta {
                            acc_matmul(ga, bp, gv.transpose());
                        } else {
                            acc_matmul(ga, gv, bp.transpose());
                        }
                    }
                    // dB' = A'^T G, so dB = A'^T G (no tb) or G^T A' (tb).
                    if let Some(gb) = sinks.target(lower, b) {
                        let ap = if ta { av.transpose() } else { av };
                        if tb {
                            acc_matmul(gb, gv.transpose(), ap);
                        } else {
                            acc_matmul(gb, ap.transpose(), gv);
                        }
                    }
                }
                Op::Affine { x, w, b }
                | Op::AffineRelu { x, w, b }
                | Op::ResidualRelu { x, w, b, .. } => {
                    if !matches!(ops[i], Op::Affine { .. }) {
                        // Through the ReLU, in place: nothing reads this node's gradient
                        // after its own backward rule.
                        // A select rather than a branch, so the loop vectorizes (same
                        // values: zero where the output is <= 0, else kept).
                        for (d, &o) in g.data.iter_mut().zip(&values[i].data) {
                            *d = if o <= T::ZERO { T::ZERO } else { *d };
                        }
                    }
                    let gv = g.view();
                    let m = g.rows;
                    if let Op::ResidualRelu { skip, .. } = ops[i]
                        && let Some(gs) = sinks.target(lower, skip)
                    {
                        for (d, s) in gs.zeroed().iter_mut().zip(&g.data) {
                            *d += *s;
                        }
                    }
                    if let Some(gw) = sinks.target(lower, w) {
                        let xv = val(x).mat();
                        acc_matmul(gw, xv.transpose(), gv);
                    }
                    if let Some(gb) = sinks.target(lower, b) {
                        for (j, d) in gb.zeroed().iter_mut().enumerate() {
                            *d += g.data[j * m..(j + 1) * m].iter().sum::<T>();
                        }
                    }
                    if let Some(gx) = sinks.target(lower, x) {
                        let wv = val(w).mat();
                        acc_matmul(gx, gv, wv.transpose());
                    }
                }
                Op::AddBias { x, b } => {
                    let gs = &g.data;
                    let m = g.rows;
                    if let Some(gx) = sinks.target(lower, x) {
                        for (d, s) in gx.zeroed().iter_mut().zip(gs) {
                            *d += *s;
                        }
                    }
                    if let Some(gb) = sinks.target(lower, b) {
                        for (j, d) in gb.zeroed().iter_mut().enumerate() {
                            *d += gs[j * m..(j + 1) * m].iter().sum::<T>();
                        }
                    }
                }
                Op::Add { a, b } => {
                    for v in [a, b] {
                        if let Some(gv) = sinks.target(lower, v) {
                            for (d, s) in gv.zeroed().iter_mut().zip(&g.data) {
                                *d += *s;
                            }
                        }
                    }
                }
                Op::Relu { x } => {
                    let out = &values[i].data;
                    if let Some(gx) = sinks.target(lower, x) {
                        for ((d, s), &o) in gx.zeroed().iter_mut().zip(&g.data).zip(out) {
                            if o > T::ZERO {
                                *d += *s;
                            }
                        }
                    }
                }
                Op::Gather { x } => {
                    let idx = &indices[i];
                    let m = g.rows;
                    if let Some(gx) = sinks.target(lower, x) {
                        let d = gx.zeroed();
                        for (r, (&k, s)) in idx.iter().zip(&g.data).enumerate() {
                            d[r + k * m] += *s;
                        }
                    }
                }
                Op::Mse { pred, target } => {
                    let p = val(pred).data;
                    let tv = val(target).data;
                    let c = T::from_f64(2.0) * g.data[0] / T::from_usize(p.len().max(1));
                    if let Some(gp) = sinks.target(lower, pred) {
                        for ((d, a), b) in gp.zeroed().iter_mut().zip(p).zip(tv) {
                            *d += c * (*a - *b);
                        }
                    }
                    if let Some(gt) = sinks.target(lower, target) {
                        for ((d, a), b) in gt.zeroed().iter_mut().zip(p).zip(tv) {
                            *d -= c * (*a - *b);
                        }
                    }
                }
                Op::Huber {
                    pred,
                    target,
                    delta,
                } => {
                    let p = val(pred).data;
                    let tv = val(target).data;
                    let c = g.data[0] / T::from_usize(p.len().max(1));
                    if let Some(gp) = sinks.target(lower, pred) {
                        for ((d, a), b) in gp.zeroed().iter_mut().zip(p).zip(tv) {
                            *d += c * (*a - *b).clamp(-delta, delta);
                        }
                    }
                    if let Some(gt) = sinks.target(lower, target) {
                        for ((d, a), b) in gt.zeroed().iter_mut().zip(p).zip(tv) {
                            *d -= c * (*a - *b).clamp(-delta, delta);
                        }
                    }
                }
                Op::Sum { x } => {
                    let s = g.data[0];
                    if let Some(gx) = sinks.target(lower, x) {
                        gx.zeroed().iter_mut().for_each(|d| *d += s);
                    }
                }
                Op::Mean { x } => {
                    if let Some(gx) = sinks.target(lower, x) {
                        let d = gx.zeroed();
                        let s = g.data[0] / T::from_usize(d.len().max(1));
                        d.iter_mut().for_each(|v| *v += s);
                    }
                }
                Op::Scale { x, c } => {
                    if let Some(gx) = sinks.target(lower, x) {
                        for (d, s) in gx.zeroed().iter_mut().zip(&g.data) {
                            *d += c * *s;
                        }
                    }
                }
            }
        }
        // Parameters the loss does not depend on (or that this recording never read)
        // have gradient zero.
        for (k, fresh) in sinks.param_fresh.iter().enumerate() {
            if *fresh {
                sinks.param_grads.slice_mut(ParamId(k)).fill(T::ZERO);
            }
        }
    }
}
