//! A batch of states as one row-major buffer: `len` rows of `width` features each.
//!
//! [`States`] is how every layer passes states around (query sets, rollout batches,
//! recorded partial rollouts): one allocation, rows contiguous, viewable as a faer matrix
//! without copying. On disk (JSON) a batch is a list of rows, `[[s0, s1, ...], ...]`.

use faer::MatRef;
use serde::{Deserialize, Serialize};

use crate::{Error, Result, Scalar};

/// `len` states of `width` features, row-major.
///
/// ```
/// use ssw::states::States;
/// let mut s = States::new(2);
/// s.push(&[1.0, 2.0]);
/// s.push(&[3.0, 4.0]);
/// assert_eq!(s.len(), 2);
/// assert_eq!(s.row(1), &[3.0, 4.0]);
/// assert_eq!(s.view()[(1, 0)], 3.0);
/// s.retain_rows(&[false, true]);
/// assert_eq!(s.as_slice(), &[3.0, 4.0]);
/// ```
#[derive(Clone, Debug, Default, PartialEq)]
pub struct States {
    width: usize,
    data: Vec<Scalar>,
}

impl States {
    /// An empty batch of states with `width` features.
    pub fn new(width: usize) -> Self {
        States {
            width,
            data: Vec::new(),
        }
    }

    /// An empty batch with room for `rows` states (no reallocation until then).
    pub fn with_capacity(width: usize, rows: usize) -> Self {
        States {
            width,
            data: Vec::with_capacity(width * rows),
        }
    }

    /// `rows` states of `width` zeros.
    pub fn zeros(width: usize, rows: usize) -> Self {
        States {
            width,
            data: vec![0.0; width * rows],
        }
    }

    /// From row-major values; errors when their count is not a multiple of `width`.
    pub fn from_flat(width: usize, data: Vec<Scalar>) -> Result<Self> {
        if width == 0 && !data.is_empty() || width > 0 && !data.len().is_multiple_of(width) {
            return Err(Error::shape(
                "states",
                format!("a multiple of {width} values"),
                data.len(),
            ));
        }
        Ok(States { width, data })
    }

    /// From rows, each of `width` values; errors name the first row of another width.
    pub fn from_rows<R: AsRef<[Scalar]>>(width: usize, rows: &[R]) -> Result<Self> {
        let mut out = States::with_capacity(width, rows.len());
        for (i, r) in rows.iter().enumerate() {
            let r = r.as_ref();
            if r.len() != width {
                return Err(Error::shape(format!("state {i}"), width, r.len()));
            }
            out.data.extend_from_slice(r);
        }
        Ok(out)
    }

    /// Features per state.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Number of states.
    pub fn len(&self) -> usize {
        self.data.len().checked_div(self.width).unwrap_or(0)
    }

    /// Whether there are no states.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }

    /// State `i`.
    ///
    /// # Panics
    /// If `i` is out of range.
    #[track_caller]
    pub fn row(&self, i: usize) -> &[Scalar] {
        &self.data[i * self.width..(i + 1) * self.width]
    }

    /// State `i`, mutably.
    ///
    /// # Panics
    /// If `i` is out of range.
    #[track_caller]
    pub fn row_mut(&mut self, i: usize) -> &mut [Scalar] {
        &mut self.data[i * self.width..(i + 1) * self.width]
    }

    /// The states in order.
    pub fn rows(&self) -> impl ExactSizeIterator<Item = &[Scalar]> + '_ {
        // `chunks_exact` needs a non-zero size; a width-0 batch holds no values.
        self.data.chunks_exact(self.width.max(1))
    }

    /// Appends a state.
    ///
    /// # Panics
    /// If `state` does not have [`width`](Self::width) features.
    #[track_caller]
    pub fn push(&mut self, state: &[Scalar]) {
        assert_eq!(state.len(), self.width, "States::push: wrong state width");
        self.data.extend_from_slice(state);
    }

    /// Appends every state of `other` (an empty `other` of any width appends nothing).
    ///
    /// # Panics
    /// If `other` holds states of another width.
    #[track_caller]
    pub fn extend_from(&mut self, other: &States) {
        if other.is_empty() {
            return;
        }
        assert_eq!(
            other.width, self.width,
            "States::extend_from: widths differ"
        );
        self.data.extend_from_slice(&other.data);
    }

    /// The states at `indices`, in that order.
    ///
    /// # Panics
    /// If an index is out of range.
    #[track_caller]
    pub fn select(&self, indices: &[usize]) -> States {
        let mut out = States::with_capacity(self.width, indices.len());
        for &i in indices {
            out.data.extend_from_slice(self.row(i));
        }
        out
    }

    /// Keeps the states whose flag in `keep` is set, in order (a missing flag drops).
    pub fn retain_rows(&mut self, keep: &[bool]) {
        let w = self.width;
        let mut kept = 0;
        for (i, _) in keep.iter().enumerate().filter(|(_, k)| **k) {
            if i >= self.len() {
                break;
            }
            if kept != i {
                self.data.copy_within(i * w..(i + 1) * w, kept * w);
            }
            kept += 1;
        }
        self.data.truncate(kept * w);
    }

    /// Keeps the first `rows` states.
    pub fn truncate(&mut self, rows: usize) {
        self.data.truncate(rows * self.width);
    }

    /// Sets the number of states to `rows`, new ones zero (keeps the allocation).
    pub fn resize(&mut self, rows: usize) {
        self.data.resize(rows * self.width, 0.0);
    }

    /// Every value, row-major.
    pub fn as_slice(&self) -> &[Scalar] {
        &self.data
    }

    /// Every value, row-major and mutable.
    pub fn as_mut_slice(&mut self) -> &mut [Scalar] {
        &mut self.data
    }

    /// The batch as a `len x width` faer matrix (no copy).
    pub fn view(&self) -> MatRef<'_, Scalar> {
        MatRef::from_row_major_slice(&self.data, self.len(), self.width)
    }

    /// The states as separate rows.
    pub fn to_rows(&self) -> Vec<Vec<Scalar>> {
        self.rows().map(<[Scalar]>::to_vec).collect()
    }
}

impl Serialize for States {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        use serde::ser::SerializeSeq;
        let mut seq = s.serialize_seq(Some(self.len()))?;
        for r in self.rows() {
            seq.serialize_element(r)?;
        }
        seq.end()
    }
}

impl<'de> Deserialize<'de> for States {
    /// A list of equally long rows; an empty list is a batch of width 0.
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        let rows = Vec::<Vec<Scalar>>::deserialize(d)?;
        let width = rows.first().map_or(0, Vec::len);
        States::from_rows(width, &rows).map_err(serde::de::Error::custom)
    }
}

/// A borrowed list of `(state, action)` queries: `states.len() == actions.len()`.
#[derive(Clone, Copy, Debug)]
pub struct Queries<'a> {
    /// The states.
    pub states: &'a States,
    /// One action per state.
    pub actions: &'a [usize],
}

impl<'a> Queries<'a> {
    /// Pairs `states` with `actions`; errors when their counts differ.
    pub fn new(states: &'a States, actions: &'a [usize]) -> Result<Self> {
        if states.len() != actions.len() {
            return Err(Error::shape("query actions", states.len(), actions.len()));
        }
        Ok(Queries { states, actions })
    }

    /// Number of queries.
    pub fn len(&self) -> usize {
        self.actions.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }

    /// Errors unless every state has `width` features and every action is below
    /// `n_actions`; `what` names the set.
    pub fn check(&self, what: &str, width: usize, n_actions: usize) -> Result<()> {
        if self.states.len() != self.actions.len() {
            return Err(Error::shape(
                format!("{what}: actions"),
                self.states.len(),
                self.actions.len(),
            ));
        }
        if !self.states.is_empty() && self.states.width() != width {
            return Err(Error::shape(
                format!("{what}: state width"),
                width,
                self.states.width(),
            ));
        }
        if let Some(i) = self.actions.iter().position(|&a| a >= n_actions) {
            return Err(Error::input(
                format!("{what}, query {i}"),
                format!("action {} out of range 0..{n_actions}", self.actions[i]),
            ));
        }
        Ok(())
    }
}

/// An owned list of `(state, action)` queries.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct QuerySet {
    /// The states.
    pub states: States,
    /// One action per state.
    pub actions: Vec<usize>,
}

impl QuerySet {
    /// An empty set of queries on states of `width` features.
    pub fn new(width: usize) -> Self {
        QuerySet {
            states: States::new(width),
            actions: Vec::new(),
        }
    }

    /// Appends a query.
    ///
    /// # Panics
    /// If `state` does not have the set's width.
    #[track_caller]
    pub fn push(&mut self, state: &[Scalar], action: usize) {
        self.states.push(state);
        self.actions.push(action);
    }

    /// Number of queries.
    pub fn len(&self) -> usize {
        self.actions.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }

    /// The queries, borrowed.
    pub fn queries(&self) -> Queries<'_> {
        Queries {
            states: &self.states,
            actions: &self.actions,
        }
    }
}
