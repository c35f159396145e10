//! Training steps: forward, backward and Adam on one batch, allocation-free after the
//! first step.
//!
//! A [`Trainer`] owns the tape, the gradient buffer and the optimizer state of one
//! network. These losses cover the project: regression of every output (model-based nets),
//! regression of the output picked per row by an action index (Q-networks: FQE and DQN),
//! with a mean squared or Huber loss, and the binary cross-entropy of one logit (learned
//! termination); and two likelihoods of a behavior model: the softmax cross-entropy of
//! logits against logged actions and the Gaussian negative log-likelihood of logged
//! action vectors. A non-finite loss is reported as an error and
//! the parameters are left untouched.

use faer::MatRef;
use serde::{Deserialize, Serialize};

use super::adam::{Adam, AdamConfig};
use super::float::Float;
use super::mlp::Network;
use super::params::Params;
use super::tape::{Recorder, Tape, Var};
use crate::checked::Checked;
use crate::{Error, Result, Scalar};

/// The regression loss of a training step.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Loss {
    /// Mean squared error.
    Mse,
    /// Mean Huber loss with the given threshold.
    Huber {
        /// Where the loss turns from quadratic to linear.
        delta: Scalar,
    },
}

/// The reusable state for training one network: tape, gradients, Adam.
#[derive(Debug)]
pub struct Trainer<T: Float = f64> {
    tape: Tape<T>,
    grads: Params<T>,
    adam: Adam<T>,
}

impl<T: Float> Trainer<T> {
    /// A trainer for `net` with the given (checked) Adam configuration.
    pub fn new(net: &Network<T>, adam: &Checked<AdamConfig>) -> Self {
        Trainer {
            tape: Tape::new(),
            grads: net.params().zeros_like(),
            adam: Adam::new(adam, net.params()),
        }
    }

    /// Steps taken so far.
    pub fn steps(&self) -> u64 {
        self.adam.steps()
    }

    /// One step regressing every output of `net` on `x` onto `y` (mean squared error).
    /// Returns the loss before the update.
    ///
    /// # Errors
    /// If the shapes of `x` and `y` do not fit `net`, or the loss or a gradient is not
    /// finite ([`Error::NonFinite`]).
    pub fn regression_step(
        &mut self,
        net: &mut Network<T>,
        x: MatRef<'_, T>,
        y: MatRef<'_, T>,
    ) -> Result<T> {
        check_batch(net, x, y.nrows())?;
        if y.ncols() != net.outputs() {
            return Err(Error::shape(
                "regression targets",
                format!("{} columns", net.outputs()),
                y.ncols(),
            ));
        }
        self.output_step(net, (x, y), |rec, out, yv| rec.mse(out, yv))
    }

    /// One step of the binary cross-entropy of `net`'s single output, read as a logit,
    /// against the targets `y` (one column, each in `[0, 1]`). Returns the loss before the
    /// update.
    ///
    /// # Errors
    /// If the shapes do not fit `net` (which must have one output), or the loss or a
    /// gradient is not finite ([`Error::NonFinite`]).
    pub fn logistic_step(
        &mut self,
        net: &mut Network<T>,
        x: MatRef<'_, T>,
        y: MatRef<'_, T>,
    ) -> Result<T> {
        check_batch(net, x, y.nrows())?;
        if y.ncols() != 1 || net.outputs() != 1 {
            return Err(Error::shape(
                "logistic targets and outputs",
                "1 column each",
                format!("{} and {}", y.ncols(), net.outputs()),
            ));
        }
        self.output_step(net, (x, y), |rec, out, yv| rec.bce_logits(out, yv))
    }

    /// One step of the softmax cross-entropy of `net`'s outputs, read as logits, against
    /// one action per row of `x` (a discrete policy's likelihood). Returns the loss
    /// before the update.
    ///
    /// # Errors
    /// If the shapes do not fit `net`, an action is out of range, or the loss or a
    /// gradient is not finite ([`Error::NonFinite`]).
    pub fn softmax_step(
        &mut self,
        net: &mut Network<T>,
        x: MatRef<'_, T>,
        actions: &[usize],
    ) -> Result<T> {
        check_batch(net, x, actions.len())?;
        if let Some(&a) = actions.iter().find(|&&a| a >= net.outputs()) {
            return Err(Error::input(
                "actions",
                format!("action {a} out of range for {} outputs", net.outputs()),
            ));
        }
        let dummy = MatRef::from_column_major_slice(&[], 0, 0);
        self.output_step(net, (x, dummy), |rec, out, _| {
            rec.softmax_xent(out, actions)
        })
    }

    /// One step of the Gaussian negative log-likelihood of `y` (`rows x k`) under
    /// `net`'s `2k` outputs, the means then the log standard deviations clamped to
    /// `log_std` (a density model of a box's actions). Returns the loss before the
    /// update.
    ///
    /// # Errors
    /// If the shapes do not fit `net` (`2k` outputs), or the loss or a gradient is not
    /// finite ([`Error::NonFinite`]).
    pub fn gaussian_step(
        &mut self,
        net: &mut Network<T>,
        x: MatRef<'_, T>,
        y: MatRef<'_, T>,
        log_std: (T, T),
    ) -> Result<T> {
        check_batch(net, x, y.nrows())?;
        if net.outputs() != 2 * y.ncols() {
            return Err(Error::shape(
                "Gaussian outputs",
                format!("{} (a mean and a log-std per target column)", 2 * y.ncols()),
                net.outputs(),
            ));
        }
        self.output_step(net, (x, y), |rec, out, yv| {
            rec.gaussian_nll(out, yv, log_std)
        })
    }

    /// One step of `loss(outputs, targets)` on `net`'s whole output (the shapes checked by
    /// the caller): forward, a finite loss or an error, backward, Adam.
    fn output_step(
        &mut self,
        net: &mut Network<T>,
        (x, y): (MatRef<'_, T>, MatRef<'_, T>),
        loss: impl FnOnce(&mut Recorder<'_, T>, Var, Var) -> Var,
    ) -> Result<T> {
        let value = {
            let mut rec = self.tape.record(net.params());
            let xv = rec.input(x);
            let yv = rec.input(y);
            let out = net.forward(&mut rec, xv);
            let l = loss(&mut rec, out, yv);
            let value = rec.value(l)[(0, 0)];
            if !value.is_finite() {
                return Err(non_finite(self.adam.steps(), value));
            }
            rec.backward(l, &mut self.grads);
            value
        };
        self.adam.step(net.params_mut(), &self.grads);
        Ok(value)
    }

    /// One step regressing output `actions[i]` of row `i` onto `y[i]`. Returns the loss
    /// before the update.
    ///
    /// # Errors
    /// If the shapes do not fit `net`, an action is out of range, or the loss or a
    /// gradient is not finite ([`Error::NonFinite`]).
    pub fn q_step(
        &mut self,
        net: &mut Network<T>,
        x: MatRef<'_, T>,
        actions: &[usize],
        y: &[T],
        loss: Loss,
    ) -> Result<T> {
        check_batch(net, x, y.len())?;
        if actions.len() != x.nrows() {
            return Err(Error::shape("actions", x.nrows(), actions.len()));
        }
        if let Some(&a) = actions.iter().find(|&&a| a >= net.outputs()) {
            return Err(Error::input(
                "actions",
                format!("action {a} out of range for {} outputs", net.outputs()),
            ));
        }
        let value = {
            let mut rec = self.tape.record(net.params());
            let xv = rec.input(x);
            let yv = rec.input_with(y.len(), 1, |mut dst| {
                for (i, &v) in y.iter().enumerate() {
                    dst[(i, 0)] = v;
                }
            });
            let q = net.forward(&mut rec, xv);
            let qa = rec.gather(q, actions);
            let l = match loss {
                Loss::Mse => rec.mse(qa, yv),
                Loss::Huber { delta } => rec.huber(qa, yv, T::from_f64(delta)),
            };
            let value = rec.value(l)[(0, 0)];
            if !value.is_finite() {
                return Err(non_finite(self.adam.steps(), value));
            }
            rec.backward(l, &mut self.grads);
            value
        };
        self.adam.step(net.params_mut(), &self.grads);
        Ok(value)
    }
}

fn check_batch<T: Float>(net: &Network<T>, x: MatRef<'_, T>, targets: usize) -> Result<()> {
    if x.ncols() != net.inputs() {
        return Err(Error::shape(
            "batch inputs",
            format!("{} columns", net.inputs()),
            x.ncols(),
        ));
    }
    if targets != x.nrows() {
        return Err(Error::shape("batch targets", x.nrows(), targets));
    }
    Ok(())
}

fn non_finite<T: Float>(step: u64, value: T) -> Error {
    Error::NonFinite {
        context: format!("training loss {value} at step {}", step + 1),
    }
}
