//! What a fitted FQE member predicts: `Q(s, a)` for raw states and actions, discrete
//! ([`FqeMember::q`]) or a box's vectors ([`FqeMember::q_continuous`]), scaled as the
//! member's training data was ([`FqeData`](super::FqeData)), with the step input
//! appended for a member that reads one (docs/method.md §14.24).

use faer::Mat;

use super::fqe::FqeMember;
use crate::nn::{Float, Predictor};
use crate::scaling::FeatureScaler;
use crate::states::{Queries, States};
use crate::{Error, Result, Scalar};

impl<T: Float> FqeMember<T> {
    /// `Q(s_i, a_i)` for raw states and actions. A member that reads the step (its
    /// `steps`) reads query `i` at step `at[i]`, or at step 0 (a fresh start of the
    /// horizon) without `at`.
    ///
    /// # Errors
    /// If the queries do not fit the scaler's width or the network's actions, or `at`
    /// does not hold one step per query.
    pub fn q(
        &self,
        scaler: &FeatureScaler,
        queries: Queries<'_>,
        at: Option<&[usize]>,
        pred: &mut Predictor<T>,
    ) -> Result<Vec<Scalar>> {
        queries.check("FQE queries", scaler.dim(), self.net.outputs())?;
        let states = queries.states;
        let x = self.inputs(queries.len(), scaler.dim(), at, |i, j| {
            scaler.scale(j, states.row(i)[j])
        })?;
        let q = pred.predict(&self.net, x.as_ref())?;
        Ok(queries
            .actions
            .iter()
            .enumerate()
            .map(|(i, &a)| q[(i, a)].to_f64())
            .collect())
    }

    /// `Q(s_i, a_i)` of a continuous-action member for raw states and action vectors
    /// (the inputs of [`FqeData::continuous_in`]), the step read as [`q`](Self::q) reads
    /// it.
    ///
    /// # Errors
    /// If the widths do not fit the scaler, the bounds or the network, the counts
    /// differ, or `at` does not hold one step per query.
    pub fn q_continuous(
        &self,
        scaler: &FeatureScaler,
        (bounds, states, actions): (&crate::env::ActionBox, &States, &States),
        at: Option<&[usize]>,
        pred: &mut Predictor<T>,
    ) -> Result<Vec<Scalar>> {
        let (d, k) = (scaler.dim(), bounds.dim());
        let extra = usize::from(self.steps.is_some());
        if states.width() != d || actions.width() != k || self.net.inputs() != d + k + extra {
            return Err(Error::shape(
                "continuous FQE queries",
                format!("{d} state and {k} action values"),
                format!("{} and {}", states.width(), actions.width()),
            ));
        }
        if states.len() != actions.len() {
            return Err(Error::shape("query actions", states.len(), actions.len()));
        }
        let x = self.inputs(states.len(), d + k, at, |i, j| {
            if j < d {
                scaler.scale(j, states.row(i)[j])
            } else {
                bounds.scale(j - d, actions.row(i)[j - d])
            }
        })?;
        let q = pred.predict(&self.net, x.as_ref())?;
        Ok((0..states.len()).map(|i| q[(i, 0)].to_f64()).collect())
    }

    /// The network's input rows: `w` values per query from `value`, then the step input
    /// if the member reads one.
    fn inputs(
        &self,
        n: usize,
        w: usize,
        at: Option<&[usize]>,
        value: impl Fn(usize, usize) -> Scalar,
    ) -> Result<Mat<T>> {
        if let Some(at) = at
            && at.len() != n
        {
            return Err(Error::shape("FQE query steps", n, at.len()));
        }
        let Some(steps) = self.steps else {
            return Ok(Mat::from_fn(n, w, |i, j| T::from_f64(value(i, j))));
        };
        let step = |i: usize| at.map_or(0, |a| a[i]);
        Ok(Mat::from_fn(n, w + 1, |i, j| {
            T::from_f64(if j < w {
                value(i, j)
            } else {
                steps.encode(step(i))
            })
        }))
    }
}
