//! Ensemble predictions on a set of queries: a `members x queries` matrix.
//!
//! [`Predictions`] is what every estimator returns and every combiner reads: entry
//! `(k, i)` is member `k`'s prediction for query `i`. Storage is query-major (each
//! query's member values contiguous, as in a column-major faer matrix), because
//! combining works one query at a time. On disk (JSON) the matrix is a list of member
//! rows, `[[member 0's predictions...], [member 1's...], ...]`.

use faer::MatRef;
use serde::{Deserialize, Serialize};

use crate::{Error, Result, Scalar};

/// A `members x queries` matrix of predictions (see the [module documentation](self)).
///
/// ```
/// use ssw::predictions::Predictions;
/// let p = Predictions::from_member_rows(&[vec![1.0, 2.0, 3.0], vec![1.5, 2.5, 3.5]]).unwrap();
/// assert_eq!((p.members(), p.queries()), (2, 3));
/// assert_eq!(p.query(1), &[2.0, 2.5]);
/// assert_eq!(p.get(1, 2), 3.5);
/// ```
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Predictions {
    members: usize,
    queries: usize,
    /// Query-major: query `i`'s members at `i * members .. (i + 1) * members`.
    values: Vec<Scalar>,
}

impl Predictions {
    /// All-zero predictions.
    pub fn zeros(members: usize, queries: usize) -> Self {
        Predictions {
            members,
            queries,
            values: vec![0.0; members * queries],
        }
    }

    /// From one row per member, each with one value per query; errors on ragged rows.
    pub fn from_member_rows<R: AsRef<[Scalar]>>(rows: &[R]) -> Result<Self> {
        let queries = rows.first().map_or(0, |r| r.as_ref().len());
        let mut p = Predictions::zeros(rows.len(), queries);
        for (k, r) in rows.iter().enumerate() {
            let r = r.as_ref();
            if r.len() != queries {
                return Err(Error::shape(
                    format!("predictions of member {k}"),
                    format!("{queries} queries (as member 0)"),
                    r.len(),
                ));
            }
            p.set_member(k, r);
        }
        Ok(p)
    }

    /// From query-major values (`members` per query); errors when the count does not
    /// divide.
    pub fn from_query_major(members: usize, values: Vec<Scalar>) -> Result<Self> {
        if members == 0 && !values.is_empty()
            || members > 0 && !values.len().is_multiple_of(members)
        {
            return Err(Error::shape(
                "predictions",
                format!("a multiple of {members} values"),
                values.len(),
            ));
        }
        Ok(Predictions {
            members,
            queries: values.len().checked_div(members).unwrap_or(0),
            values,
        })
    }

    /// Number of members (rows).
    pub fn members(&self) -> usize {
        self.members
    }

    /// Number of queries (columns).
    pub fn queries(&self) -> usize {
        self.queries
    }

    /// Member `k`'s prediction for query `i`.
    ///
    /// # Panics
    /// If `k` or `i` is out of range.
    #[track_caller]
    pub fn get(&self, k: usize, i: usize) -> Scalar {
        assert!(k < self.members, "Predictions::get: member out of range");
        self.values[i * self.members + k]
    }

    /// Sets member `k`'s prediction for query `i`.
    ///
    /// # Panics
    /// If `k` or `i` is out of range.
    #[track_caller]
    pub fn set(&mut self, k: usize, i: usize, v: Scalar) {
        assert!(k < self.members, "Predictions::set: member out of range");
        self.values[i * self.members + k] = v;
    }

    /// Every member's prediction for query `i`.
    ///
    /// # Panics
    /// If `i` is out of range.
    #[track_caller]
    pub fn query(&self, i: usize) -> &[Scalar] {
        &self.values[i * self.members..(i + 1) * self.members]
    }

    /// Member `k`'s predictions, one per query.
    ///
    /// # Panics
    /// If `k` is out of range.
    #[track_caller]
    pub fn member(&self, k: usize) -> impl ExactSizeIterator<Item = Scalar> + '_ {
        assert!(k < self.members, "Predictions::member: member out of range");
        (0..self.queries).map(move |i| self.values[i * self.members + k])
    }

    /// Sets member `k`'s predictions.
    ///
    /// # Panics
    /// If `k` is out of range or `values` does not have one value per query.
    #[track_caller]
    pub fn set_member(&mut self, k: usize, values: &[Scalar]) {
        assert!(
            k < self.members,
            "Predictions::set_member: member out of range"
        );
        assert_eq!(
            values.len(),
            self.queries,
            "Predictions::set_member: wrong length"
        );
        for (i, &v) in values.iter().enumerate() {
            self.values[i * self.members + k] = v;
        }
    }

    /// Every value, query-major.
    pub fn as_slice(&self) -> &[Scalar] {
        &self.values
    }

    /// The matrix as a faer view (`members x queries`, no copy).
    pub fn view(&self) -> MatRef<'_, Scalar> {
        MatRef::from_column_major_slice(&self.values, self.members, self.queries)
    }

    /// One row per member.
    pub fn member_rows(&self) -> Vec<Vec<Scalar>> {
        (0..self.members)
            .map(|k| self.member(k).collect())
            .collect()
    }
}

impl Serialize for Predictions {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        use serde::ser::SerializeSeq;
        let mut seq = s.serialize_seq(Some(self.members))?;
        for k in 0..self.members {
            let row: Vec<Scalar> = self.member(k).collect();
            seq.serialize_element(&row)?;
        }
        seq.end()
    }
}

impl<'de> Deserialize<'de> for Predictions {
    /// A list of equally long member rows.
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        let rows = Vec::<Vec<Scalar>>::deserialize(d)?;
        Predictions::from_member_rows(&rows).map_err(serde::de::Error::custom)
    }
}
