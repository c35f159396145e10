//! A batch of states as one row-major buffer: `len` rows of `width` features each.
//!
//! [`States`] is how every layer passes states around (query sets, rollout batches,
//! recorded partial rollouts): one allocation, rows contiguous, viewable as a faer matrix
//! without copying. On disk (JSON) a batch is a list of rows, `[[s0, s1, ...], ...]`.

use faer::MatRef;
use serde::{Deserialize, Serialize};

use crate::env::ActionSpace;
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

/// The actions of a list of queries, owned: one action index per query (`Vec<usize>`, a
/// discrete action space) or one row of values per query ([`States`], a box). Everything
/// that holds queries is generic over it, discrete by default.
pub trait QueryColumn: Clone + std::fmt::Debug + PartialEq + Send + Sync {
    /// The borrowed form: `[usize]` or [`States`].
    type Rows: ?Sized + std::fmt::Debug + Sync;

    /// The actions, borrowed.
    fn rows(&self) -> &Self::Rows;

    /// Number of actions in `rows`.
    fn count(rows: &Self::Rows) -> usize;

    /// The actions of `rows` at `ids`, in that order.
    ///
    /// # Panics
    /// If an id is out of range.
    fn select(rows: &Self::Rows, ids: &[usize]) -> Self;

    /// Appends `rows`.
    ///
    /// # Panics
    /// If `rows` has another width (a box).
    fn extend_from(&mut self, rows: &Self::Rows);

    /// Errors unless every action of `rows` lies in `space` (an index below its action
    /// count, or a row of its width within its bounds); `what` names the set.
    ///
    /// # Errors
    /// Naming the first query that does not fit.
    fn check_in(rows: &Self::Rows, what: &str, space: &ActionSpace) -> Result<()>;

    /// The actions as indices, if they are.
    fn indices(rows: &Self::Rows) -> Option<&[usize]>;

    /// The actions as rows of values, if they are.
    fn vectors(rows: &Self::Rows) -> Option<&States>;
}

impl QueryColumn for Vec<usize> {
    type Rows = [usize];
    fn rows(&self) -> &[usize] {
        self
    }
    fn count(rows: &[usize]) -> usize {
        rows.len()
    }
    #[track_caller]
    fn select(rows: &[usize], ids: &[usize]) -> Self {
        ids.iter().map(|&i| rows[i]).collect()
    }
    fn extend_from(&mut self, rows: &[usize]) {
        self.extend_from_slice(rows);
    }
    fn check_in(rows: &[usize], what: &str, space: &ActionSpace) -> Result<()> {
        let Some(n_actions) = space.n_discrete() else {
            return Err(Error::input(
                what,
                format!("action indices for a box of continuous actions ({space})"),
            ));
        };
        if let Some(i) = rows.iter().position(|&a| a >= n_actions) {
            return Err(Error::input(
                format!("{what}, query {i}"),
                format!("action {} out of range 0..{n_actions}", rows[i]),
            ));
        }
        Ok(())
    }
    fn indices(rows: &[usize]) -> Option<&[usize]> {
        Some(rows)
    }
    fn vectors(_: &[usize]) -> Option<&States> {
        None
    }
}

impl QueryColumn for States {
    type Rows = States;
    fn rows(&self) -> &States {
        self
    }
    fn count(rows: &States) -> usize {
        rows.len()
    }
    #[track_caller]
    fn select(rows: &States, ids: &[usize]) -> Self {
        States::select(rows, ids)
    }
    #[track_caller]
    fn extend_from(&mut self, rows: &States) {
        States::extend_from(self, rows);
    }
    fn check_in(rows: &States, what: &str, space: &ActionSpace) -> Result<()> {
        let Some(bounds) = space.as_box() else {
            return Err(Error::input(
                what,
                format!("vector actions for a discrete action space ({space})"),
            ));
        };
        if !rows.is_empty() && rows.width() != bounds.dim() {
            return Err(Error::shape(
                format!("{what}: action width"),
                bounds.dim(),
                rows.width(),
            ));
        }
        for (i, a) in States::rows(rows).enumerate() {
            if let Some(j) = bounds.violation(a) {
                return Err(Error::input(
                    format!("{what}, query {i}"),
                    format!(
                        "action a{j} = {} outside its bounds [{}, {}]",
                        a[j],
                        bounds.low()[j],
                        bounds.high()[j]
                    ),
                ));
            }
        }
        Ok(())
    }
    fn indices(_: &States) -> Option<&[usize]> {
        None
    }
    fn vectors(rows: &States) -> Option<&States> {
        Some(rows)
    }
}

/// A borrowed list of `(state, action)` queries: `states.len()` equals the number of
/// actions. Discrete (`C = Vec<usize>`, actions a `&[usize]`) unless `C` says otherwise.
pub struct Queries<'a, C: QueryColumn = Vec<usize>> {
    /// The states.
    pub states: &'a States,
    /// One action per state.
    pub actions: &'a C::Rows,
}

impl<C: QueryColumn> Clone for Queries<'_, C> {
    fn clone(&self) -> Self {
        *self
    }
}

impl<C: QueryColumn> Copy for Queries<'_, C> {}

impl<C: QueryColumn> std::fmt::Debug for Queries<'_, C> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Queries")
            .field("states", self.states)
            .field("actions", &self.actions)
            .finish()
    }
}

impl<'a> Queries<'a> {
    /// Pairs `states` with discrete `actions`; errors when their counts differ.
    ///
    /// # Errors
    /// If the counts differ.
    pub fn new(states: &'a States, actions: &'a [usize]) -> Result<Self> {
        Queries::of(states, actions)
    }
}

impl<'a, C: QueryColumn> Queries<'a, C> {
    /// Pairs `states` with `actions` of any kind; errors when their counts differ.
    ///
    /// # Errors
    /// If the counts differ.
    pub fn of(states: &'a States, actions: &'a C::Rows) -> Result<Self> {
        if states.len() != C::count(actions) {
            return Err(Error::shape(
                "query actions",
                states.len(),
                C::count(actions),
            ));
        }
        Ok(Queries { states, actions })
    }

    /// Number of queries.
    pub fn len(&self) -> usize {
        C::count(self.actions)
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Errors unless there is one action per state, every state has `width` features and
    /// every action lies in `space`; `what` names the set.
    ///
    /// # Errors
    /// Naming what does not fit.
    pub fn check_in(&self, what: &str, width: usize, space: &ActionSpace) -> Result<()> {
        if self.states.len() != self.len() {
            return Err(Error::shape(
                format!("{what}: actions"),
                self.states.len(),
                self.len(),
            ));
        }
        if !self.states.is_empty() && self.states.width() != width {
            return Err(Error::shape(
                format!("{what}: state width"),
                width,
                self.states.width(),
            ));
        }
        C::check_in(self.actions, what, space)
    }
}

impl Queries<'_> {
    /// Errors unless every state has `width` features and every action is below
    /// `n_actions`; `what` names the set.
    ///
    /// # Errors
    /// Naming what does not fit.
    pub fn check(&self, what: &str, width: usize, n_actions: usize) -> Result<()> {
        self.check_in(what, width, &ActionSpace::Discrete(n_actions))
    }
}

/// An owned list of `(state, action)` queries (discrete unless `C` says otherwise).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct QuerySet<C: QueryColumn = Vec<usize>> {
    /// The states.
    pub states: States,
    /// One action per state.
    pub actions: C,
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
}

impl QuerySet<States> {
    /// An empty set of queries on states of `width` features with actions of `dim`
    /// values.
    pub fn new_box(width: usize, dim: usize) -> Self {
        QuerySet {
            states: States::new(width),
            actions: States::new(dim),
        }
    }

    /// Appends a query.
    ///
    /// # Panics
    /// If `state` or `action` does not have the set's width.
    #[track_caller]
    pub fn push_box(&mut self, state: &[Scalar], action: &[Scalar]) {
        self.states.push(state);
        self.actions.push(action);
    }
}

impl<C: QueryColumn> QuerySet<C> {
    /// Number of queries.
    pub fn len(&self) -> usize {
        C::count(self.actions.rows())
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The queries, borrowed.
    pub fn queries(&self) -> Queries<'_, C> {
        Queries {
            states: &self.states,
            actions: self.actions.rows(),
        }
    }

    /// Appends every query of `other`.
    ///
    /// # Panics
    /// If `other`'s states or actions have another width.
    #[track_caller]
    pub fn extend_from(&mut self, other: &QuerySet<C>) {
        self.states.extend_from(&other.states);
        self.actions.extend_from(other.actions.rows());
    }
}
