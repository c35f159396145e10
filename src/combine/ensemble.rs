//! A method's ensemble predictions on a set of (state, action) tuples, validated.

use faer::MatRef;

use crate::{Error, Result, Scalar};

/// Predictions of one method's ensemble members on a list of tuples: for every tuple,
/// one value per member. At least two members (a spread needs two), every value finite,
/// every tuple with the same number of members.
#[derive(Clone, Debug, PartialEq)]
pub struct Ensemble {
    members: usize,
    /// Tuple-major: tuple `i`'s members at `i * members .. (i + 1) * members`.
    values: Vec<Scalar>,
}

impl Ensemble {
    /// From rows, one per tuple, each holding every member's prediction. `what` names the
    /// set in errors (e.g. `method "fqe" reference`).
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

    /// From a `members x tuples` matrix (one row per member).
    pub fn from_members_by_tuples(what: &str, m: MatRef<'_, Scalar>) -> Result<Self> {
        let (members, tuples) = (m.nrows(), m.ncols());
        let mut values = Vec::with_capacity(members * tuples);
        for t in 0..tuples {
            for k in 0..members {
                values.push(m[(k, t)]);
            }
        }
        Self::from_flat(what, members, values)
    }

    /// From tuple-major values with `members` values per tuple.
    pub fn from_flat(what: &str, members: usize, values: Vec<Scalar>) -> Result<Self> {
        if !values.is_empty() && members < 2 {
            return Err(Error::input(
                what,
                format!("{members} member(s): a standard deviation needs at least 2"),
            ));
        }
        if members > 0 && !values.len().is_multiple_of(members) {
            return Err(Error::shape(
                what,
                format!("a multiple of {members} values"),
                values.len(),
            ));
        }
        if let Some(pos) = values.iter().position(|v| !v.is_finite()) {
            return Err(Error::input(
                format!("{what}, tuple {}, member {}", pos / members, pos % members),
                format!("prediction {} is not finite", values[pos]),
            ));
        }
        Ok(Ensemble { members, values })
    }

    /// Number of members.
    pub fn members(&self) -> usize {
        self.members
    }

    /// Number of tuples.
    pub fn tuples(&self) -> usize {
        self.values.len().checked_div(self.members).unwrap_or(0)
    }

    /// Every member's prediction for tuple `i`.
    pub fn tuple(&self, i: usize) -> &[Scalar] {
        &self.values[i * self.members..(i + 1) * self.members]
    }
}
