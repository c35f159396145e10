//! When a model rollout ends (docs/method.md §7a): by the task's declared rule (a goal,
//! termination regions), by a classifier each member learns from the log's
//! terminations, or only at the horizon.
//!
//! The classifier reads the scaled physical features of the next state (the time step
//! aside: the horizon is known, and a time limit is a cut, not a termination) through
//! `2 x 64` ReLU layers to one logit. Its labels are the logged transitions that
//! terminated: `done`, except a step the horizon explains (a time limit's cut is never a
//! terminal label, and a log's `truncated` rows are not `done`). Terminations are rare
//! (one step per terminated episode), so training draws balanced minibatches, half of
//! them terminations, and the logit is then shifted by the log odds of the training
//! data's termination rate against the batches' (`ln(pi / (1 - pi)) - ln(rho / (1 -
//! rho))`), which makes its probabilities those of the data again. Training stops on the
//! validation log loss, like the other nets ([`super::nets`]).
//!
//! A rollout ends on a step when a uniform draw from the query's own termination stream
//! falls below the predicted probability: an unbiased sample of the learned rule, one
//! draw per live query and step, so results do not depend on batch composition or
//! thread count.

use faer::{Mat, MatRef};
use rand::RngExt;
use serde::{Deserialize, Serialize};

use super::config::MbeConfig;
pub use super::config::Termination;
use super::nets::EarlyStop;
use crate::data::{ActionColumn, Dataset, Transition};
use crate::env::Task;
use crate::nn::{AdamConfig, Float, NetSpec, Network, Predictor, Trainer, cast_mat};
use crate::scaling::FeatureScaler;
use crate::seed::Rng;
use crate::states::States;
use crate::{Error, Result, Scalar};

/// Whether the time step (or the step count) reaches the horizon at `tr`'s next state: an
/// end the horizon explains.
pub fn reaches_horizon<A>(tr: &Transition<'_, A>, task: &dyn Task) -> bool {
    tr.t + 1 >= task.horizon() || time_limit_reached(task, tr.next_state)
}

/// Whether `state`'s time feature (if any) has reached the horizon.
pub fn time_limit_reached(task: &dyn Task, state: &[Scalar]) -> bool {
    task.time_feature()
        .is_some_and(|t| state[t] >= task.horizon() as Scalar)
}

/// Whether a logged transition terminated its episode: `done`, except where the horizon
/// explains the end.
pub fn logged_termination<A>(tr: &Transition<'_, A>, task: &dyn Task) -> bool {
    tr.terminated && !reaches_horizon(tr, task)
}

/// Whether a logged transition ended its episode under `rule` (the steps whose reward
/// the termination-aware reward model learns apart): for the declared rule a terminal
/// step into a state the rule ends in, for the learned one a logged termination, and
/// none without termination.
pub fn ends_episode<A>(tr: &Transition<'_, A>, task: &dyn Task, rule: Termination) -> bool {
    match rule {
        Termination::Declared => tr.terminated && task.is_goal(tr.next_state),
        Termination::Learned => logged_termination(tr, task),
        Termination::None => false,
    }
}

/// Hidden widths of the termination classifier.
const HIDDEN: [usize; 2] = [64, 64];

/// A learned termination classifier's fit and validation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TerminationRecord {
    /// Training transitions, and how many of them terminated.
    pub train: (usize, usize),
    /// Validation transitions, and how many of them terminated.
    pub val: (usize, usize),
    /// Steps trained.
    pub steps: usize,
    /// Validation log loss at every check.
    pub val_curve: Vec<Scalar>,
    /// The kept weights' validation log loss (mean per transition, natural log).
    pub val_log_loss: Scalar,
    /// The log loss of predicting the training termination rate everywhere, on the
    /// validation split: a classifier that learned anything is below it.
    pub base_log_loss: Scalar,
    /// Of the validation transitions predicted to terminate (probability >= 0.5), the
    /// share that did (`None`: none predicted).
    pub precision: Option<Scalar>,
    /// Of the validation transitions that terminated, the share predicted to (`None`:
    /// none terminated).
    pub recall: Option<Scalar>,
}

/// A fitted termination classifier.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(bound = "T: Float")]
pub struct TerminationNet<T: Float = f64> {
    /// Predicts the balanced-batch logit of "this step terminated" from the scaled
    /// physical features of the next state.
    pub net: Network<T>,
    /// Added to the net's logit to give the data's odds (see the [module
    /// documentation](self)).
    pub logit_offset: Scalar,
    /// Its fit and validation.
    pub record: TerminationRecord,
}

/// A member's learned termination rule.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", bound = "T: Float")]
pub enum LearnedTermination<T: Float = f64> {
    /// A classifier.
    Net(Box<TerminationNet<T>>),
    /// The member's training split holds no termination: its rollouts never terminate.
    Never {
        /// Training transitions.
        transitions: usize,
    },
}

impl<T: Float> LearnedTermination<T> {
    /// The classifier's record (`None` for a rule that never terminates).
    pub fn record(&self) -> Option<&TerminationRecord> {
        match self {
            LearnedTermination::Net(n) => Some(&n.record),
            LearnedTermination::Never { .. } => None,
        }
    }
}

/// How a member's rollouts end besides the horizon.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", bound = "T: Float")]
pub enum RolloutEnds<T: Float = f64> {
    /// The task's declared rule (the default; left out of saved members).
    #[default]
    Declared,
    /// The member's learned rule.
    Learned(LearnedTermination<T>),
    /// Only the horizon.
    Horizon,
}

impl<T: Float> RolloutEnds<T> {
    /// Whether this is the declared rule (saved members leave it out).
    pub fn is_declared(&self) -> bool {
        matches!(self, RolloutEnds::Declared)
    }

    /// Which [`Termination`] this is.
    pub fn kind(&self) -> Termination {
        match self {
            RolloutEnds::Declared => Termination::Declared,
            RolloutEnds::Learned(_) => Termination::Learned,
            RolloutEnds::Horizon => Termination::None,
        }
    }

    /// Whether a query's own state ends the episode before any step: the declared rule
    /// or the time limit (a learned rule judges steps, not states given as queries).
    pub fn starts_terminal(&self, task: &dyn Task, state: &[Scalar]) -> bool {
        match self {
            RolloutEnds::Declared => task.is_terminal(state),
            _ => time_limit_reached(task, state),
        }
    }

    /// Whether each of the first `ends.len()` predicted next states `next` ends its
    /// rollout by termination (not the horizon), into `ends`. A learned classifier's
    /// probability is compared with one uniform draw per row from `rngs`.
    ///
    /// # Errors
    /// If the classifier fails.
    pub(super) fn step_ends(
        &self,
        task: &dyn Task,
        scaler: &FeatureScaler,
        (next, rngs): (&States, &mut [Rng]),
        scratch: &mut TerminationScratch<T>,
        ends: &mut [bool],
    ) -> Result<()> {
        let m = ends.len();
        match self {
            RolloutEnds::Declared => {
                for (i, e) in ends.iter_mut().enumerate() {
                    *e = task.is_goal(next.row(i));
                }
            }
            RolloutEnds::Horizon | RolloutEnds::Learned(LearnedTermination::Never { .. }) => {
                ends.fill(false);
            }
            RolloutEnds::Learned(LearnedTermination::Net(net)) => {
                let time = task.time_feature();
                let w = task.state_dim() - usize::from(time.is_some());
                scratch.x.clear();
                scratch.x.resize(m * w, T::ZERO);
                for i in 0..m {
                    let row = next.row(i);
                    for (k, j) in (0..row.len()).filter(|&j| Some(j) != time).enumerate() {
                        scratch.x[k * m + i] = T::from_f64(scaler.scale(j, row[j]));
                    }
                }
                let x = MatRef::from_column_major_slice(&scratch.x, m, w);
                let logits = scratch.pred.predict(&net.net, x)?;
                for (i, e) in ends.iter_mut().enumerate() {
                    let p = sigmoid(logits[(i, 0)].to_f64() + net.logit_offset);
                    let u: Scalar = rngs[i].random();
                    *e = u < p;
                }
            }
        }
        Ok(())
    }
}

/// The buffers of a learned rule's rollout step.
#[derive(Debug)]
pub(super) struct TerminationScratch<T: Float> {
    x: Vec<T>,
    pred: Predictor<T>,
}

impl<T: Float> Default for TerminationScratch<T> {
    fn default() -> Self {
        TerminationScratch {
            x: Vec::new(),
            pred: Predictor::new(),
        }
    }
}

/// `1 / (1 + e^-z)`.
fn sigmoid(z: Scalar) -> Scalar {
    if z >= 0.0 {
        1.0 / (1.0 + (-z).exp())
    } else {
        let e = z.exp();
        e / (1.0 + e)
    }
}

/// The classifier's inputs (scaled physical next-state features) and labels of `data`.
fn termination_data<A: ActionColumn>(
    data: &Dataset<A>,
    task: &dyn Task,
    scaler: &FeatureScaler,
) -> (Mat<Scalar>, Vec<bool>) {
    let time = task.time_feature();
    let d = data.state_dim();
    let w = d - usize::from(time.is_some());
    let mut x = Mat::zeros(data.len(), w);
    let mut labels = Vec::with_capacity(data.len());
    for i in 0..data.len() {
        let tr = data.step(i);
        for (k, j) in (0..d).filter(|&j| Some(j) != time).enumerate() {
            x[(i, k)] = scaler.scale(j, tr.next_state[j]);
        }
        labels.push(logged_termination(&tr, task));
    }
    (x, labels)
}

/// Validation of a classifier's probabilities `p` against `labels`: (log loss, precision,
/// recall at 0.5).
fn validation(p: &[Scalar], labels: &[bool]) -> (Scalar, Option<Scalar>, Option<Scalar>) {
    let (mut loss, mut tp, mut fp, mut pos) = (0.0, 0usize, 0usize, 0usize);
    for (&q, &y) in p.iter().zip(labels) {
        let q = q.clamp(1e-12, 1.0 - 1e-12);
        loss -= if y { q.ln() } else { (1.0 - q).ln() };
        let said = q >= 0.5;
        tp += usize::from(said && y);
        fp += usize::from(said && !y);
        pos += usize::from(y);
    }
    let ratio = |a: usize, b: usize| (b > 0).then(|| a as Scalar / b as Scalar);
    (
        loss / p.len().max(1) as Scalar,
        ratio(tp, tp + fp),
        ratio(tp, pos),
    )
}

/// A training set split by class: the rows of `x` that terminated (`pos`) and the others.
struct Classes<'a, T> {
    x: &'a Mat<T>,
    pos: &'a [usize],
    neg: &'a [usize],
}

/// A validation check: the net's validation log loss (`None` without validation data).
type Validate<'a, T> = dyn Fn(&Network<T>, &mut Predictor<T>) -> Result<Option<Scalar>> + 'a;

/// Trains `net` on balanced minibatches of `classes` (half terminations) with early
/// stopping on `validate`; returns the kept net, the steps taken and the validation curve.
fn train_balanced<T: Float>(
    mut net: Network<T>,
    classes: &Classes<'_, T>,
    config: &MbeConfig,
    rng: &mut Rng,
    (pred, validate): (&mut Predictor<T>, &Validate<'_, T>),
) -> Result<(Network<T>, usize, Vec<Scalar>)> {
    let (b, w) = (config.batch.max(2), classes.x.ncols());
    let b_pos = b / 2;
    let mut trainer = Trainer::new(&net, &AdamConfig::with_lr(config.lr).check()?);
    let (mut x, mut y) = (Mat::<T>::zeros(b, w), Mat::<T>::zeros(b, 1));
    let mut stop = EarlyStop::new(&net, config.patience);
    let mut step = 0;
    while step < config.max_steps {
        for k in 0..b {
            let (from, label) = if k < b_pos {
                (classes.pos, T::ONE)
            } else {
                (classes.neg, T::ZERO)
            };
            let i = from[rng.random_range(0..from.len())];
            for j in 0..w {
                x[(k, j)] = classes.x[(i, j)];
            }
            y[(k, 0)] = label;
        }
        trainer
            .logistic_step(&mut net, x.as_ref(), y.as_ref())
            .map_err(|e| Error::NonFinite {
                context: format!("step {}: {e}", step + 1),
            })?;
        step += 1;
        if step % config.check_every != 0 {
            continue;
        }
        let Some(loss) = validate(&net, pred)? else {
            continue;
        };
        if stop.check(&net, loss) {
            break;
        }
    }
    let (best, _, curve) = stop.finish(net);
    Ok((best, step, curve))
}

/// Fits a member's termination classifier on `train`, validating on `val` (see the
/// [module documentation](self)), from the stream `rng`: Adam at `config.lr` on balanced
/// minibatches of `config.batch`, a validation check every `config.check_every` steps,
/// at most `config.max_steps` steps and `config.patience` checks without improvement.
///
/// # Errors
/// If every training transition terminated (there is nothing to tell apart), the task's
/// bounds are invalid, or training fails.
pub fn fit_termination<T: Float, A: ActionColumn>(
    (train, val): (&Dataset<A>, &Dataset<A>),
    task: &dyn Task,
    config: &MbeConfig,
    rng: &mut Rng,
    name: &str,
) -> Result<LearnedTermination<T>> {
    let scaler = task.scaler()?;
    let (tx, ty) = termination_data(train, task, &scaler);
    let (vx, vy) = termination_data(val, task, &scaler);
    let pos: Vec<usize> = (0..ty.len()).filter(|&i| ty[i]).collect();
    let neg: Vec<usize> = (0..ty.len()).filter(|&i| !ty[i]).collect();
    if pos.is_empty() {
        return Ok(LearnedTermination::Never {
            transitions: ty.len(),
        });
    }
    if neg.is_empty() {
        return Err(Error::input(
            name,
            "every training transition terminated: a termination model has nothing to tell apart",
        ));
    }
    let b = config.batch.max(2);
    let b_pos = b / 2;
    let pi = pos.len() as Scalar / ty.len() as Scalar;
    let rho = b_pos as Scalar / b as Scalar;
    let logit_offset = (pi / (1.0 - pi)).ln() - (rho / (1.0 - rho)).ln();
    let (txt, vxt) = (cast_mat::<T>(tx.as_ref()), cast_mat::<T>(vx.as_ref()));
    let classes = Classes {
        x: &txt,
        pos: &pos,
        neg: &neg,
    };
    let net = Network::<T>::init_in(NetSpec::plain(tx.ncols(), &HIDDEN, 1), rng)?;
    let mut pred = Predictor::new();
    let probabilities = |net: &Network<T>, pred: &mut Predictor<T>| -> Result<Vec<Scalar>> {
        let z = pred.predict(net, vxt.as_ref())?;
        Ok((0..z.nrows())
            .map(|i| sigmoid(z[(i, 0)].to_f64() + logit_offset))
            .collect())
    };
    let validate = |net: &Network<T>, pred: &mut Predictor<T>| -> Result<Option<Scalar>> {
        if vy.is_empty() {
            return Ok(None);
        }
        Ok(Some(validation(&probabilities(net, pred)?, &vy).0))
    };
    let (best, step, curve) = train_balanced(net, &classes, config, rng, (&mut pred, &validate))
        .map_err(|e| match e {
            Error::NonFinite { context } => Error::NonFinite {
                context: format!("{name}/termination, {context}"),
            },
            e => e,
        })?;
    let (val_log_loss, precision, recall) = validation(&probabilities(&best, &mut pred)?, &vy);
    let base = vec![pi; vy.len()];
    let (base_log_loss, _, _) = validation(&base, &vy);
    Ok(LearnedTermination::Net(Box::new(TerminationNet {
        net: best,
        logit_offset,
        record: TerminationRecord {
            train: (ty.len(), pos.len()),
            val: (vy.len(), vy.iter().filter(|&&y| y).count()),
            steps: step,
            val_curve: curve,
            val_log_loss,
            base_log_loss,
            precision,
            recall,
        },
    })))
}
