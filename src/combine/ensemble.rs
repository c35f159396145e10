//! A method's ensemble predictions on a set of (state, action) tuples, validated.

use crate::predictions::Predictions;
use crate::{Error, Result, Scalar};

/// Predictions of one method's ensemble members on a list of tuples, checked for what
/// combining needs: at least two members (a spread needs two) and every value finite.
#[derive(Clone, Debug, PartialEq)]
pub struct Ensemble {
    predictions: Predictions,
}

impl Ensemble {
    /// From rows, one per tuple, each holding every member's prediction. `what` names the
    /// set in errors (e.g. `method "fqe" reference`).
    ///
    /// # Errors
    /// If rows are ragged, there are fewer than two members, or a value is not finite
    /// (the error names `what`, the row and the member).
    pub fn from_rows<R: AsRef<[Scalar]>>(what: &str, rows: &[R]) -> Result<Self> {
        let members = rows.first().map_or(0, |r| r.as_ref().len());
        let mut values = Vec::with_capacity(rows.len() * members);
        for (i, row) in rows.iter().enumerate() {
            let row = row.as_ref();
            if row.len() != members {
                return Err(Error::input(
                    format!("{what}, tuple {i}"),
                    format!(
                        "has {} member predictions but tuple 0 has {members} (ragged rows)",
                        row.len()
                    ),
                ));
            }
            values.extend_from_slice(row);
        }
        Self::from_flat(what, members, values)
    }

    /// From a `members x tuples` prediction matrix.
    ///
    /// # Errors
    /// If there are fewer than two members or a value is not finite.
    pub fn from_predictions(what: &str, predictions: Predictions) -> Result<Self> {
        let members = predictions.members();
        if predictions.queries() > 0 && members < 2 {
            return Err(Error::input(
                what,
                format!("{members} member(s): a standard deviation needs at least 2"),
            ));
        }
        if let Some(pos) = predictions.as_slice().iter().position(|v| !v.is_finite()) {
            return Err(Error::input(
                format!("{what}, tuple {}, member {}", pos / members, pos % members),
                format!("prediction {} is not finite", predictions.as_slice()[pos]),
            ));
        }
        Ok(Ensemble { predictions })
    }

    /// From tuple-major values with `members` values per tuple.
    ///
    /// # Errors
    /// If `values` is not a whole number of tuples, there are fewer than two members, or
    /// a value is not finite.
    pub fn from_flat(what: &str, members: usize, values: Vec<Scalar>) -> Result<Self> {
        if !values.is_empty() && members < 2 {
            return Err(Error::input(
                what,
                format!("{members} member(s): a standard deviation needs at least 2"),
            ));
        }
        let predictions = Predictions::from_query_major(members, values)
            .map_err(|e| Error::input(what, e.to_string()))?;
        Self::from_predictions(what, predictions)
    }

    /// Number of members.
    pub fn members(&self) -> usize {
        self.predictions.members()
    }

    /// Number of tuples.
    pub fn tuples(&self) -> usize {
        self.predictions.queries()
    }

    /// Every member's prediction for tuple `i`.
    pub fn tuple(&self, i: usize) -> &[Scalar] {
        self.predictions.query(i)
    }

    /// The validated predictions.
    pub fn predictions(&self) -> &Predictions {
        &self.predictions
    }
}
