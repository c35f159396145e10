//! Gradient checks: a recording's analytic gradients against central differences.
//!
//! [`GradCheck::run`] records a loss (any closure building a `1 x 1` node on a
//! [`Recorder`]), back-propagates once, then perturbs every checked parameter entry by
//! `+-step` and re-records the loss. The error of an entry is
//! `|analytic - numeric| / max(|analytic|, |numeric|, floor)`: relative for gradients
//! above `floor`, absolute (scaled by `1 / floor`) below. A value that must be checked
//! against its gradient, such as a network input, goes in as a parameter tensor of the
//! recording.
//!
//! Central differences are exact up to `O(step^2)` only where the loss is smooth, so the
//! report also gives the recording's distance from the nearest ReLU kink
//! ([`Recorder::relu_margin`], fused ReLUs included): a check is trustworthy when no
//! perturbation can cross one ([`GradReport::kink_free`]).
//!
//! ```
//! use faer::mat;
//! use ssw::nn::{GradCheck, ParamLayout, Params};
//!
//! let mut layout = ParamLayout::new();
//! let w = layout.push(2, 1);
//! let mut params = Params::zeros(layout);
//! params.slice_mut(w).copy_from_slice(&[0.5, -1.5]);
//! let x = mat![[1.0, 2.0], [3.0, -1.0]];
//! let target = mat![[0.3], [0.7]];
//! let report = GradCheck::default().run(&params, None, |rec| {
//!     let xv = rec.input(x.as_ref());
//!     let wv = rec.param(w);
//!     let y = rec.matmul(xv, wv);
//!     let t = rec.input(target.as_ref());
//!     rec.mse(y, t)
//! });
//! assert!(report.kink_free());
//! assert!(report.worst_error < 1e-8, "{report:?}");
//! ```

use super::params::{ParamId, Params};
use super::tape::{Recorder, Tape, Var};
use crate::Scalar;

/// How a gradient check perturbs and measures. `Default`: step `1e-5`, floor `1e-3`,
/// kink margin `1e-3` (100 steps).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GradCheck {
    /// Central-difference step `h`: the numeric gradient is `(L(p + h) - L(p - h)) / 2h`.
    pub step: Scalar,
    /// Gradients below this magnitude are compared absolutely (see the module docs).
    pub floor: Scalar,
    /// The smallest distance of any ReLU input from 0 for which the check is trusted.
    pub kink_margin: Scalar,
}

impl Default for GradCheck {
    fn default() -> Self {
        GradCheck {
            step: 1e-5,
            floor: 1e-3,
            kink_margin: 1e-3,
        }
    }
}

/// Where the worst disagreement of a check was.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GradEntry {
    /// The parameter tensor.
    pub tensor: ParamId,
    /// Row of the entry in its tensor.
    pub row: usize,
    /// Column of the entry in its tensor.
    pub col: usize,
    /// Index of the entry in the flat parameter buffer.
    pub flat: usize,
    /// The tape's gradient there.
    pub analytic: Scalar,
    /// The central difference there.
    pub numeric: Scalar,
}

/// The outcome of a [`GradCheck`].
#[derive(Clone, Debug, PartialEq)]
pub struct GradReport {
    /// The largest error over the checked entries (0 when none were checked).
    pub worst_error: Scalar,
    /// The entry with that error.
    pub worst: Option<GradEntry>,
    /// Entries checked.
    pub checked: usize,
    /// The smallest `|input|` of any ReLU in the recording (`inf` without ReLUs).
    pub relu_margin: Scalar,
    /// The margin the check was run with.
    pub kink_margin: Scalar,
}

impl GradReport {
    /// Whether every ReLU input lies at least the configured margin from its kink, so no
    /// perturbation of the check crossed one and the numeric gradients are meaningful.
    pub fn kink_free(&self) -> bool {
        self.relu_margin >= self.kink_margin
    }
}

impl GradCheck {
    /// Checks the gradient of `build`'s loss with respect to `params` at the flat
    /// `entries` (every entry when `None`). `build` is called once for the analytic
    /// gradient and twice per entry; it must record the same computation every time.
    ///
    /// # Panics
    /// If the recorded loss is not `1 x 1` or an entry is out of range.
    #[track_caller]
    pub fn run<F>(&self, params: &Params, entries: Option<&[usize]>, build: F) -> GradReport
    where
        F: Fn(&mut Recorder<'_>) -> Var,
    {
        let mut tape = Tape::new();
        let mut grads = params.zeros_like();
        let relu_margin = {
            let mut rec = tape.record(params);
            let loss = build(&mut rec);
            let margin = rec.relu_margin();
            rec.backward(loss, &mut grads);
            margin
        };
        let all: Vec<usize>;
        let entries = match entries {
            Some(e) => e,
            None => {
                all = (0..params.as_slice().len()).collect();
                &all
            }
        };
        let mut p = params.clone();
        let mut report = GradReport {
            worst_error: 0.0,
            worst: None,
            checked: 0,
            relu_margin,
            kink_margin: self.kink_margin,
        };
        let loss_at = |tape: &mut Tape, p: &Params| {
            let mut rec = tape.record(p);
            let l = build(&mut rec);
            rec.value(l)[(0, 0)]
        };
        for &k in entries {
            let x0 = p.as_slice()[k];
            p.as_mut_slice()[k] = x0 + self.step;
            let up = loss_at(&mut tape, &p);
            p.as_mut_slice()[k] = x0 - self.step;
            let down = loss_at(&mut tape, &p);
            p.as_mut_slice()[k] = x0;
            let numeric = (up - down) / (2.0 * self.step);
            let analytic = grads.as_slice()[k];
            let err =
                (analytic - numeric).abs() / analytic.abs().max(numeric.abs()).max(self.floor);
            report.checked += 1;
            if report.worst.is_none() || err > report.worst_error {
                report.worst_error = err;
                report.worst = Some(locate(params, k, analytic, numeric));
            }
        }
        report
    }
}

/// The tensor, row and column of flat entry `k` (tensors are column-major).
fn locate(params: &Params, k: usize, analytic: Scalar, numeric: Scalar) -> GradEntry {
    let layout = params.layout();
    let mut start = 0;
    for t in 0..layout.len() {
        let (rows, cols) = layout.shape(ParamId(t));
        if k < start + rows * cols {
            let local = k - start;
            return GradEntry {
                tensor: ParamId(t),
                row: local % rows,
                col: local / rows,
                flat: k,
                analytic,
                numeric,
            };
        }
        start += rows * cols;
    }
    panic!("gradient check: entry {k} is beyond the {start} parameters");
}
