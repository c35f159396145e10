//! What both of a member's models train with: the `(scaled state, encoded action)`
//! inputs and targets of a data set, and one net's fit with early stopping.

use faer::Mat;
use rand::RngExt;
use serde::{Deserialize, Serialize};

use super::config::MbeConfig;
use crate::data::{ActionColumn, Dataset};
use crate::env::ActionSpace;
use crate::nn::{AdamConfig, Float, NetSpec, Network, Predictor, Trainer, cast_mat};
use crate::scaling::FeatureScaler;
use crate::seed::Rng;
use crate::{Error, Result, Scalar};

/// Model inputs and targets of a data set.
pub(super) struct ModelData {
    /// `(scaled state, one-hot action)` per transition.
    pub(super) x: Mat<Scalar>,
    /// The reward per transition.
    pub(super) reward: Mat<Scalar>,
    /// The change of each physical feature, in scaled units.
    pub(super) delta: Mat<Scalar>,
}

/// Per-feature standard deviation of the scaled changes (floored so constant features
/// do not divide by zero).
pub(super) fn delta_scales(delta: &Mat<Scalar>) -> Vec<Scalar> {
    let n = delta.nrows().max(2) as Scalar;
    (0..delta.ncols())
        .map(|j| {
            let mean = (0..delta.nrows()).map(|i| delta[(i, j)]).sum::<Scalar>() / n;
            let var = (0..delta.nrows())
                .map(|i| (delta[(i, j)] - mean).powi(2))
                .sum::<Scalar>()
                / (n - 1.0);
            var.sqrt().max(1e-6)
        })
        .collect()
}

pub(super) fn standardize(delta: &mut Mat<Scalar>, scales: &[Scalar]) {
    for j in 0..delta.ncols() {
        for i in 0..delta.nrows() {
            delta[(i, j)] /= scales[j];
        }
    }
}

/// Number of learned (physical) features: all but the time step, if there is one.
pub(super) fn learned(d: usize, time: Option<usize>) -> usize {
    d - usize::from(time.is_some())
}

pub(super) fn model_data<A: ActionColumn>(
    data: &Dataset<A>,
    scaler: &FeatureScaler,
    space: &ActionSpace,
    time: Option<usize>,
) -> ModelData {
    let (n, d, w) = (data.len(), data.state_dim(), space.width());
    let mut z = vec![0.0; d];
    let mut z2 = vec![0.0; d];
    let mut code = vec![0.0; w];
    let mut x = Mat::zeros(n, d + w);
    let mut delta = Mat::zeros(n, learned(d, time));
    for i in 0..n {
        scaler.scale_into(data.state(i), &mut z);
        scaler.scale_into(data.next_state(i), &mut z2);
        for j in 0..d {
            x[(i, j)] = z[j];
        }
        data.actions.encode(i, space, &mut code);
        for (j, &c) in code.iter().enumerate() {
            x[(i, d + j)] = c;
        }
        for (k, j) in (0..d).filter(|&j| Some(j) != time).enumerate() {
            delta[(i, k)] = z2[j] - z[j];
        }
    }
    ModelData {
        x,
        reward: Mat::from_fn(n, 1, |i, _| data.rewards[i]),
        delta,
    }
}

/// One fitted net's training record.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NetRecord {
    /// Validation MSE at every check.
    pub val_curve: Vec<Scalar>,
    /// Steps trained.
    pub steps: usize,
    /// The best validation MSE (that of the kept weights).
    pub best_val: Scalar,
}

/// Fits one net on `(inputs, targets)` pairs with early stopping on the validation pair
/// (docs/method.md §7): Adam, uniform minibatches, a validation check every
/// `check_every` steps, `patience` checks without improvement, the best weights kept.
/// The net trains in precision `T` on the data rounded to it; validation errors are
/// computed in `f64`.
pub(super) fn fit_net<T: Float>(
    spec: NetSpec,
    (train_x, train_y): (&Mat<Scalar>, &Mat<Scalar>),
    (val_x, val_y): (&Mat<Scalar>, &Mat<Scalar>),
    config: &MbeConfig,
    rng: &mut Rng,
    name: &str,
) -> Result<(Network<T>, NetRecord)> {
    let (train_x, train_y, val_x) = (
        cast_mat(train_x.as_ref()),
        cast_mat(train_y.as_ref()),
        cast_mat(val_x.as_ref()),
    );
    let mut net = Network::<T>::init_in(spec, rng)?;
    let mut trainer = Trainer::new(&net, &AdamConfig::with_lr(config.lr).check()?);
    let mut pred = Predictor::new();
    let (b, n) = (config.batch, train_x.nrows());
    let (mut x, mut y) = (
        Mat::zeros(b, train_x.ncols()),
        Mat::zeros(b, train_y.ncols()),
    );
    let mut stop = EarlyStop::new(&net, config.patience);
    let mut step = 0;
    while step < config.max_steps {
        for k in 0..b {
            let i = rng.random_range(0..n);
            for j in 0..x.ncols() {
                x[(k, j)] = train_x[(i, j)];
            }
            for j in 0..y.ncols() {
                y[(k, j)] = train_y[(i, j)];
            }
        }
        trainer
            .regression_step(&mut net, x.as_ref(), y.as_ref())
            .map_err(|e| Error::NonFinite {
                context: format!("{name}, step {}: {e}", step + 1),
            })?;
        step += 1;
        if step % config.check_every == 0 {
            let p = pred.predict(&net, val_x.as_ref())?;
            let mut se = 0.0;
            for i in 0..val_y.nrows() {
                for j in 0..val_y.ncols() {
                    se += (p[(i, j)].to_f64() - val_y[(i, j)]).powi(2);
                }
            }
            let mse = se / (val_y.nrows() * val_y.ncols()).max(1) as Scalar;
            if stop.check(&net, mse) {
                break;
            }
        }
    }
    let (best, best_val, curve) = stop.finish(net);
    Ok((
        best,
        NetRecord {
            val_curve: curve,
            steps: step,
            best_val,
        },
    ))
}

/// Early stopping on a validation loss (docs/method.md §7): the weights at the lowest loss
/// so far, the loss at every check, and when `patience` checks without improvement have
/// passed.
pub(super) struct EarlyStop<T: Float> {
    best: Network<T>,
    best_val: Scalar,
    since_best: usize,
    curve: Vec<Scalar>,
    patience: usize,
}

impl<T: Float> EarlyStop<T> {
    /// Nothing checked yet; `net` sizes the kept weights.
    pub(super) fn new(net: &Network<T>, patience: usize) -> Self {
        EarlyStop {
            best: net.clone(),
            best_val: Scalar::INFINITY,
            since_best: 0,
            curve: Vec::new(),
            patience,
        }
    }

    /// Records `net`'s validation `loss`, keeping its weights if it is the lowest yet;
    /// returns whether training should stop.
    pub(super) fn check(&mut self, net: &Network<T>, loss: Scalar) -> bool {
        self.curve.push(loss);
        if loss < self.best_val {
            self.best_val = loss;
            self.best.params_mut().copy_from(net.params());
            self.since_best = 0;
            false
        } else {
            self.since_best += 1;
            self.since_best >= self.patience
        }
    }

    /// The kept net (`last`, the trained one, when nothing was checked), its loss and the
    /// curve.
    pub(super) fn finish(self, last: Network<T>) -> (Network<T>, Scalar, Vec<Scalar>) {
        let best = if self.curve.is_empty() {
            last
        } else {
            self.best
        };
        (best, self.best_val, self.curve)
    }
}
