//! The transition model: a net predicting the change of every physical feature, in
//! scaled units divided by that change's spread over the training data (docs/method.md §7,
//! §14); the time feature advances by exactly 1.

use faer::MatRef;
use serde::{Deserialize, Serialize};

use super::config::MbeConfig;
use super::nets::{NetRecord, delta_scales, fit_net, learned, model_data, standardize};
use crate::data::{ActionColumn, Dataset};
use crate::env::Task;
use crate::nn::{Float, NetSpec, Network, Predictor};
use crate::scaling::FeatureScaler;
use crate::seed::Rng;
use crate::states::States;
use crate::{Result, Scalar};

/// A fitted transition model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(bound = "T: Float")]
pub struct TransitionModel<T: Float = f64> {
    /// Predicts the change of the physical features, in scaled units divided by
    /// `delta_scale`.
    pub net: Network<T>,
    /// Standard deviation of each scaled change over the training data.
    pub delta_scale: Vec<Scalar>,
    /// Training record of the net.
    pub record: NetRecord,
}

/// Fits the transition model on `train`, validating on `val`, from the stream `rng`.
///
/// # Errors
/// If the task's bounds are invalid or training fails.
pub fn fit_transition<T: Float, A: ActionColumn>(
    (train, val): (&Dataset<A>, &Dataset<A>),
    task: &dyn Task,
    config: &MbeConfig,
    rng: &mut Rng,
    name: &str,
) -> Result<TransitionModel<T>> {
    let (d, n_act, time) = (task.state_dim(), task.action_width(), task.time_feature());
    let scaler = task.scaler()?;
    let mut tr = model_data(train, &scaler, task.action_space(), time);
    let mut va = model_data(val, &scaler, task.action_space(), time);
    let delta_scale = delta_scales(&tr.delta);
    standardize(&mut tr.delta, &delta_scale);
    standardize(&mut va.delta, &delta_scale);
    let (net, record) = fit_net(
        NetSpec::mbe(d + n_act, learned(d, time)),
        (&tr.x, &tr.delta),
        (&va.x, &va.delta),
        config,
        rng,
        &format!("{name}/transition"),
    )?;
    Ok(TransitionModel {
        net,
        delta_scale,
        record,
    })
}

impl<T: Float> TransitionModel<T> {
    /// The predicted next state of every row of `cur` (the first `x.nrows()`), from the
    /// model inputs `x` of those rows, into `next`: physical features clamped to the
    /// task's bounds, the time feature advanced by 1.
    pub(super) fn next_states(
        &self,
        task: &dyn Task,
        scaler: &FeatureScaler,
        (x, cur): (MatRef<'_, T>, &States),
        pred: &mut Predictor<T>,
        next: &mut States,
    ) -> Result<()> {
        let (d, time) = (task.state_dim(), task.time_feature());
        let delta = pred.predict(&self.net, x)?;
        let (lo, hi) = (task.lower(), task.upper());
        for i in 0..x.nrows() {
            let mut k = 0;
            for j in 0..d {
                let v = if Some(j) == time {
                    cur.row(i)[j] + 1.0
                } else {
                    let z = x[(i, j)].to_f64() + delta[(i, k)].to_f64() * self.delta_scale[k];
                    k += 1;
                    scaler.unscale(j, z).clamp(lo[j], hi[j])
                };
                next.row_mut(i)[j] = v;
            }
        }
        Ok(())
    }
}
