//! Reverse-mode automatic differentiation on an index arena of faer matrices.
//!
//! A [`Tape`] records operations as they are applied (values are computed eagerly) into
//! an arena of nodes addressed by index. [`Tape::record`] starts a recording: it rewinds
//! the arena but keeps every node's value and gradient buffer, so recording the same
//! sequence of operations again (one training step after another) allocates nothing.
//! [`Recorder::backward`] walks the nodes in reverse and runs each node's backward rule;
//! each op reads only the values it needs (ReLU reads its output, matmul its two operands).
//!
//! Each op lives in one submodule with both of its rules: the recorder method that
//! computes its value (the forward rule) and its `Rule::backward` beside it. Adding an
//! op means writing that submodule and naming the op once in the `ops!` list below.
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
use faer::{Accum, MatMut, MatRef, Par};

use super::float::Float;
use super::params::{ParamId, Params};
use super::simd::widest;

mod affine;
mod elementwise;
mod gather;
mod likelihood;
mod loss;
mod matmul;
mod reduce;

/// A node of a recording: the result of one operation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Var(usize);

/// An op's rules beyond its forward computation (which is its recorder method).
trait Rule<T: Float>: Copy {
    /// Accumulates the gradient `g` of this op's output into its operands' gradients
    /// (`s.target`). `g` may be overwritten: nothing reads it after this rule.
    fn backward(self, g: &mut Buf<T>, s: &mut Sinks<'_, '_, T>);

    /// The smallest `|input|` of a ReLU inside this op (`inf` if it has none), from the
    /// recorded values `val`.
    fn relu_margin<'v>(self, val: &dyn Fn(Var) -> View<'v, T>) -> T {
        let _ = val;
        T::INFINITY
    }
}

/// Declares the ops: the [`Op`] enum, one variant per op type, and the dispatch of
/// their rules.
macro_rules! ops {
    ($($(#[$doc:meta])* $variant:ident($ty:ty)),* $(,)?) => {
        /// One recorded operation.
        #[derive(Clone, Copy, Debug)]
        enum Op<T: Float> {
            /// Data copied onto the tape; no gradient.
            Input,
            /// A parameter tensor, read from the borrowed [`Params`].
            Param(ParamId),
            $($(#[$doc])* $variant($ty)),*
        }

        impl<T: Float> Op<T> {
            #[inline(always)]
            fn backward(self, g: &mut Buf<T>, s: &mut Sinks<'_, '_, T>) {
                match self {
                    Op::Input | Op::Param(_) => {}
                    $(Op::$variant(op) => op.backward(g, s)),*
                }
            }

            fn relu_margin<'v>(self, val: &dyn Fn(Var) -> View<'v, T>) -> T {
                match self {
                    Op::Input | Op::Param(_) => T::INFINITY,
                    $(Op::$variant(op) => op.relu_margin(val)),*
                }
            }
        }
    };
}

ops! {
    /// `op(a) op(b)`.
    MatMul(matmul::MatMul),
    /// `x + b` with a bias row.
    AddBias(affine::AddBias),
    /// `[relu](skip + x w + b)`, fused.
    Affine(affine::Affine),
    /// `a + b`.
    Add(elementwise::Add),
    /// `max(x, 0)`.
    Relu(elementwise::Relu),
    /// `tanh(x)`.
    Tanh(elementwise::Tanh),
    /// `c * x`.
    Scale(elementwise::Scale<T>),
    /// One column per row.
    Gather(gather::Gather),
    /// Mean squared error.
    Mse(loss::Mse),
    /// Mean Huber loss.
    Huber(loss::Huber<T>),
    /// Mean binary cross-entropy of logits.
    Bce(loss::Bce),
    /// Mean softmax cross-entropy of logits against one action per row.
    SoftmaxXent(likelihood::SoftmaxXent),
    /// Mean Gaussian negative log-likelihood.
    GaussianNll(likelihood::GaussianNll<T>),
    /// Sum of all entries.
    Sum(reduce::Sum),
    /// Mean of all entries.
    Mean(reduce::Mean),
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
    #[track_caller]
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

/// What a node's backward rule reads and writes: the recorded values, the node's own
/// output and stored indices, and (through [`target`](Self::target)) the gradient buffers
/// of the nodes below it.
struct Sinks<'s, 'b, T: Float> {
    ops: &'b [Op<T>],
    values: &'b [Buf<T>],
    params: &'b Params<T>,
    /// The node's value.
    out: &'b [T],
    /// The node's stored indices (a gather's).
    indices: &'b [usize],
    /// Gradient buffers of the nodes below this one.
    lower: &'s mut [Buf<T>],
    grads: &'s mut GradSinks<'b, T>,
}

impl<'b, T: Float> Sinks<'_, 'b, T> {
    /// The value of node `v`.
    #[inline(always)]
    fn val(&self, v: Var) -> View<'b, T> {
        resolve(self.ops, self.values, self.params, v)
    }

    /// The buffer for `v`'s gradient, if it needs one; marks it written.
    #[inline(always)]
    fn target(&mut self, v: Var) -> Option<ViewMut<'_, T>> {
        self.grads.target(self.lower, v)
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

    /// The smallest `|input|` over every ReLU of this recording (`inf` if none): how far
    /// the recording is from a kink, for finite-difference checks. Fused ReLUs
    /// ([`affine_relu`](Self::affine_relu), [`residual_relu`](Self::residual_relu)) keep
    /// only their outputs, so their inputs `skip + x w + b` are recomputed here.
    pub fn relu_margin(&self) -> T {
        let t = &*self.tape;
        let val = |v: Var| resolve(&t.ops, &t.values, self.params, v);
        t.ops[..t.len]
            .iter()
            .fold(T::INFINITY, |margin, op| margin.min(op.relu_margin(&val)))
    }

    /// Back-propagates from the `1 x 1` node `loss`, overwriting `param_grads` (same
    /// layout as the recording's parameters) with d loss / d parameter (zero for
    /// parameters the loss does not depend on).
    ///
    /// # Panics
    /// If `loss` is not `1 x 1`, the recording is forward-only, or `param_grads` has
    /// another layout.
    #[track_caller]
    pub fn backward(&mut self, loss: Var, param_grads: &mut Params<T>) {
        assert!(self.grad_enabled, "backward on a forward-only recording");
        assert_eq!(self.shape(loss), (1, 1), "backward: loss must be 1x1");
        assert_eq!(
            param_grads.layout(),
            self.params.layout(),
            "backward: gradient layout differs from the parameters'"
        );
        // The elementwise rules in wide vectors (the same bits; see `simd`).
        widest::<T, _>(
            #[inline(always)]
            || self.backward_rules(loss, param_grads),
        );
    }

    #[inline(always)]
    fn backward_rules(&mut self, loss: Var, param_grads: &mut Params<T>) {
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
            let mut node = Sinks {
                ops,
                values,
                params,
                out: &values[i].data,
                indices: &indices[i],
                lower,
                grads: &mut sinks,
            };
            ops[i].backward(g, &mut node);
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
