//! The behavior policy estimated from a log that does not carry its propensities
//! (docs/method.md §20): for discrete actions a softmax network (a state's logits, one
//! per action), for a box a Gaussian with a state-dependent mean and log standard
//! deviation per dimension. Fitted by maximum likelihood on a training split of the log's
//! episodes with early stopping on a validation split, and reported by its held-out
//! log-likelihood against a state-independent baseline (the training split's action
//! frequencies, or a Gaussian with its per-dimension mean and spread) and, for discrete
//! actions, its calibration. The importance-sampling family then divides by the fitted
//! model's probability (or density) of each logged action.

use faer::{Mat, MatRef};
use rand::RngExt;
use serde::{Deserialize, Serialize};

use crate::nn::{AdamConfig, NetSpec, Network, Predictor, Trainer};
use crate::scaling::FeatureScaler;
use crate::seed::Rng;
use crate::states::States;
use crate::{Error, Result, Scalar};

/// Where an evaluation takes the behavior's propensities from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum BehaviorSource {
    /// The log's propensities where it carries them, else a model fitted to the log.
    #[cfg_attr(
        feature = "cli",
        value(help = "the log's propensities, else a behavior model fitted to the log")
    )]
    #[default]
    Estimate,
    /// The log's propensities only: without them no importance sampling.
    #[cfg_attr(
        feature = "cli",
        value(help = "the log's propensities only; without them, no importance sampling")
    )]
    LogOnly,
}

impl BehaviorSource {
    /// What a configuration written without the field means: [`BehaviorSource::LogOnly`]
    /// (evaluations before behavior models ran no importance sampling without
    /// propensities).
    pub fn log_only() -> Self {
        BehaviorSource::LogOnly
    }

    /// Whether this is [`BehaviorSource::LogOnly`].
    pub fn is_log_only(&self) -> bool {
        *self == BehaviorSource::LogOnly
    }
}

/// How a behavior model is trained.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BehaviorConfig {
    /// Hidden layer widths.
    pub hidden: Vec<usize>,
    /// Most Adam steps.
    pub max_steps: usize,
    /// Minibatch rows.
    pub batch: usize,
    /// Adam's learning rate.
    pub lr: Scalar,
    /// Steps between validation checks.
    pub check_every: usize,
    /// Checks without a better validation likelihood before stopping.
    pub patience: usize,
    /// The clamp on a Gaussian model's log standard deviations.
    pub log_std: (Scalar, Scalar),
}

impl Default for BehaviorConfig {
    fn default() -> Self {
        BehaviorConfig {
            hidden: vec![64, 64],
            max_steps: 5000,
            batch: 256,
            lr: 1e-3,
            check_every: 250,
            patience: 4,
            log_std: (-5.0, 2.0),
        }
    }
}

/// The logged actions a behavior model is fitted to or scores.
#[derive(Clone, Copy, Debug)]
pub enum LoggedActions<'a> {
    /// Action indices among `n` actions.
    Indices(&'a [usize], usize),
    /// Action vectors.
    Vectors(&'a States),
}

impl LoggedActions<'_> {
    fn len(&self) -> usize {
        match self {
            LoggedActions::Indices(a, _) => a.len(),
            LoggedActions::Vectors(v) => v.len(),
        }
    }
}

/// Which model a behavior estimate is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BehaviorKind {
    /// A softmax network over discrete actions.
    Softmax,
    /// A Gaussian with a state-dependent mean and log standard deviation.
    Gaussian,
}

/// What a fitted behavior model reports.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BehaviorReport {
    /// The model.
    pub model: BehaviorKind,
    /// Transitions it was trained on, and validated on.
    pub transitions: (usize, usize),
    /// Adam steps taken.
    pub steps: usize,
    /// Mean log-likelihood (log-density for a box) of a validation transition's action.
    pub val_log_likelihood: Scalar,
    /// The same under the state-independent baseline (see the module documentation).
    pub baseline_log_likelihood: Scalar,
    /// For discrete actions, the expected calibration error of the validation
    /// probabilities over ten equal-width bins of every (transition, action) pair.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub calibration_error: Option<Scalar>,
}

/// A behavior policy fitted to a log.
#[derive(Clone, Debug)]
pub struct BehaviorModel {
    net: Network,
    scaler: FeatureScaler,
    kind: BehaviorKind,
    log_std: (Scalar, Scalar),
    report: BehaviorReport,
}

/// Rows of the scaled states, column-major.
fn scaled(scaler: &FeatureScaler, states: &States, rows: &[usize]) -> Mat<Scalar> {
    Mat::from_fn(rows.len(), states.width(), |i, j| {
        scaler.scale(j, states.row(rows[i])[j])
    })
}

impl BehaviorModel {
    /// Fits a model of the actions `train.1` taken at `train.0` (inputs mapped by
    /// `scaler`), keeping the weights of the best validation likelihood on `val`, from
    /// the stream `rng`.
    ///
    /// # Errors
    /// If either split is empty, the actions do not match the states, or training
    /// diverges ([`Error::NonFinite`]).
    pub fn fit(
        scaler: FeatureScaler,
        (train, val): ((&States, LoggedActions<'_>), (&States, LoggedActions<'_>)),
        config: &BehaviorConfig,
        rng: &mut Rng,
    ) -> Result<Self> {
        for (what, (s, a)) in [("training", train), ("validation", val)] {
            if s.is_empty() || s.len() != a.len() {
                return Err(Error::input(
                    "behavior model",
                    format!(
                        "{what} split: {} states, {} actions (needs at least one)",
                        s.len(),
                        a.len()
                    ),
                ));
            }
        }
        let (kind, outputs) = match train.1 {
            LoggedActions::Indices(_, n) => (BehaviorKind::Softmax, n),
            LoggedActions::Vectors(v) => (BehaviorKind::Gaussian, 2 * v.width()),
        };
        let spec = NetSpec::plain(train.0.width(), &config.hidden, outputs);
        let net = Network::init(spec, rng)?;
        let mut model = BehaviorModel {
            net,
            scaler,
            kind,
            log_std: config.log_std,
            report: BehaviorReport {
                model: kind,
                transitions: (train.0.len(), val.0.len()),
                steps: 0,
                val_log_likelihood: Scalar::NAN,
                baseline_log_likelihood: baseline(train.1, val.1),
                calibration_error: None,
            },
        };
        model.train(train, val, config, rng)?;
        let ll = model.log_probs(val.0, val.1)?;
        model.report.val_log_likelihood = ll.iter().sum::<Scalar>() / ll.len() as Scalar;
        if let LoggedActions::Indices(a, n) = val.1 {
            model.report.calibration_error = Some(model.calibration(val.0, a, n)?);
        }
        Ok(model)
    }

    /// Adam on minibatches drawn with replacement, a validation check every
    /// `check_every` steps keeping the best weights, until `max_steps` or `patience`
    /// checks without improvement.
    fn train(
        &mut self,
        (ts, ta): (&States, LoggedActions<'_>),
        (vs, va): (&States, LoggedActions<'_>),
        config: &BehaviorConfig,
        rng: &mut Rng,
    ) -> Result<()> {
        let mut trainer = Trainer::new(&self.net, &AdamConfig::with_lr(config.lr).check()?);
        let (mut best, mut best_ll, mut since) = (self.net.clone(), Scalar::NEG_INFINITY, 0);
        let b = config.batch.max(1);
        let mut rows = vec![0; b];
        let mut step = 0;
        while step < config.max_steps {
            for r in rows.iter_mut() {
                *r = rng.random_range(0..ts.len());
            }
            let x = scaled(&self.scaler, ts, &rows);
            let loss = match ta {
                LoggedActions::Indices(a, _) => {
                    let picked: Vec<usize> = rows.iter().map(|&r| a[r]).collect();
                    trainer.softmax_step(&mut self.net, x.as_ref(), &picked)
                }
                LoggedActions::Vectors(v) => {
                    let y = Mat::from_fn(b, v.width(), |i, j| v.row(rows[i])[j]);
                    trainer.gaussian_step(&mut self.net, x.as_ref(), y.as_ref(), self.log_std)
                }
            };
            loss.map_err(|e| Error::NonFinite {
                context: format!("behavior model, step {}: {e}", step + 1),
            })?;
            step += 1;
            if step % config.check_every.max(1) != 0 && step < config.max_steps {
                continue;
            }
            let ll: Scalar = self.log_probs(vs, va)?.iter().sum();
            if ll > best_ll {
                (best_ll, since) = (ll, 0);
                best.params_mut().copy_from(self.net.params());
            } else {
                since += 1;
                if since >= config.patience {
                    break;
                }
            }
        }
        self.net = best;
        self.report.steps = step;
        Ok(())
    }

    /// The model's log-probability (log-density for a box) of each of `actions` at the
    /// same row of `states`.
    ///
    /// # Errors
    /// If the actions are of the other kind or do not match the states.
    pub fn log_probs(&self, states: &States, actions: LoggedActions<'_>) -> Result<Vec<Scalar>> {
        let mut out = Vec::with_capacity(states.len());
        let mut pred = Predictor::new();
        const BLOCK: usize = 4096;
        for start in (0..states.len()).step_by(BLOCK) {
            let rows: Vec<usize> = (start..states.len().min(start + BLOCK)).collect();
            let x = scaled(&self.scaler, states, &rows);
            let z = pred.predict(&self.net, x.as_ref())?;
            for (i, &r) in rows.iter().enumerate() {
                out.push(self.row_log_prob(z, i, actions, r)?);
            }
        }
        Ok(out)
    }

    /// Row `i` of the outputs `z`: the log-probability of action row `r`.
    fn row_log_prob(
        &self,
        z: MatRef<'_, Scalar>,
        i: usize,
        actions: LoggedActions<'_>,
        r: usize,
    ) -> Result<Scalar> {
        match (self.kind, actions) {
            (BehaviorKind::Softmax, LoggedActions::Indices(a, _)) => {
                let top = (0..z.ncols()).fold(Scalar::NEG_INFINITY, |m, j| m.max(z[(i, j)]));
                let sum: Scalar = (0..z.ncols()).map(|j| (z[(i, j)] - top).exp()).sum();
                Ok(z[(i, a[r])] - top - sum.ln())
            }
            (BehaviorKind::Gaussian, LoggedActions::Vectors(v)) => {
                let k = v.width();
                let (lo, hi) = self.log_std;
                Ok((0..k)
                    .map(|j| {
                        let ls = z[(i, k + j)].clamp(lo, hi);
                        let u = (v.row(r)[j] - z[(i, j)]) / ls.exp();
                        -0.5 * u * u - ls - 0.5 * (2.0 * std::f64::consts::PI).ln()
                    })
                    .sum())
            }
            _ => Err(Error::input(
                "behavior model",
                "the actions are of the other kind than the model's",
            )),
        }
    }

    /// The expected calibration error of the model's probabilities at `states` against
    /// `actions`: every (row, action) pair binned by its probability into ten equal
    /// bins, `sum_b (n_b / N) |mean probability - share taken|`.
    fn calibration(&self, states: &States, actions: &[usize], n: usize) -> Result<Scalar> {
        let (mut count, mut prob, mut hit) = ([0.0; 10], [0.0; 10], [0.0; 10]);
        for a in 0..n {
            let as_a = vec![a; actions.len()];
            let lp = self.log_probs(states, LoggedActions::Indices(&as_a, n))?;
            for (p, &taken) in lp.iter().map(|l| l.exp()).zip(actions) {
                let bin = ((p * 10.0) as usize).min(9);
                count[bin] += 1.0;
                prob[bin] += p;
                hit[bin] += if taken == a { 1.0 } else { 0.0 };
            }
        }
        let total: Scalar = count.iter().sum();
        Ok((0..10)
            .filter(|&b| count[b] > 0.0)
            .map(|b| (prob[b] - hit[b]).abs() / total)
            .sum())
    }

    /// What the fit reports.
    pub fn report(&self) -> &BehaviorReport {
        &self.report
    }
}

/// The mean validation log-likelihood of the state-independent baseline fitted on the
/// training actions: their frequencies (add-one smoothed), or a Gaussian with their
/// per-dimension mean and standard deviation.
fn baseline(train: LoggedActions<'_>, val: LoggedActions<'_>) -> Scalar {
    match (train, val) {
        (LoggedActions::Indices(t, n), LoggedActions::Indices(v, _)) => {
            let mut counts = vec![1.0; n];
            for &a in t {
                counts[a] += 1.0;
            }
            let total: Scalar = counts.iter().sum();
            v.iter().map(|&a| (counts[a] / total).ln()).sum::<Scalar>() / v.len().max(1) as Scalar
        }
        (LoggedActions::Vectors(t), LoggedActions::Vectors(v)) => {
            let k = t.width();
            let mut total = 0.0;
            for j in 0..k {
                let xs: Vec<Scalar> = t.rows().map(|r| r[j]).collect();
                let mean = xs.iter().sum::<Scalar>() / xs.len() as Scalar;
                let var =
                    xs.iter().map(|x| (x - mean).powi(2)).sum::<Scalar>() / xs.len() as Scalar;
                let ls = 0.5 * var.max(1e-12).ln();
                for r in v.rows() {
                    let u = (r[j] - mean) / ls.exp();
                    total += -0.5 * u * u - ls - 0.5 * (2.0 * std::f64::consts::PI).ln();
                }
            }
            total / v.len().max(1) as Scalar
        }
        _ => Scalar::NAN,
    }
}
