//! Logged data sets (docs/method.md §5): episodes of a behavior policy on the true environment,
//! the transition CSV they are written in, and the summaries of the paper's Table 4. Users'
//! logs come in more formats: CSV and JSON lines ([`log`]) and NumPy arrays ([`arrays`],
//! [`npz`](mod@npz)).
//!
//! ## The transition CSV format
//!
//! A header line, then one line per transition:
//!
//! ```text
//! episode,t,s0,...,s{d-1},action,reward,next_s0,...,next_s{d-1},done
//! 0,0,0.41,0.12,0,0,0,8,-1,0.411,0.121,0.001,0.001,1,false
//! ```
//!
//! `episode` and `t` are non-negative integers, `action` an integer in `0..n_actions`,
//! `done` is `true` or `false`, everything else a finite decimal number. A user's log may
//! end its rows with Gymnasium's `terminated,truncated` instead of `done` (see [`log`]). Numbers are
//! written in Rust's shortest round-trip form, so a file loads back bit-exactly.
//! Loading reports the line and field of the first malformed value.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use rand::RngExt;
use rand::seq::SliceRandom;

use crate::artifact::write_atomic;
use crate::env::{ActionSpace, Environment};
use crate::nn::Float;
use crate::policy::rollout::{EpisodeOutcome, EpisodeRequest, Starts, run_episodes};
use crate::policy::{ContinuousPolicy, Policy, PolicyScratch};
use crate::seed::{Rng, Streams, stream};
use crate::states::{QueryColumn, QuerySet, States};
use crate::{Error, Result, Scalar};
use faer::MatRef;

/// What a data set stores as its actions, one per transition: indices (`Vec<usize>`,
/// discrete actions) or rows of values ([`States`], a box of continuous actions).
pub trait ActionColumn: QueryColumn {
    /// The policies that choose such actions: [`Policy`] for indices,
    /// [`ContinuousPolicy`] for vectors.
    type Policy: ?Sized + Sync + std::fmt::Debug;

    /// `policy`'s action at each row of `states` into `out` (resized to one action per
    /// row); row `i` draws from `rngs[i]`.
    ///
    /// # Errors
    /// If the policy cannot answer (a program that failed).
    fn act(
        policy: &Self::Policy,
        states: MatRef<'_, Scalar>,
        rngs: &mut [Rng],
        scratch: &mut PolicyScratch,
        out: &mut Self,
    ) -> Result<()>;

    /// Writes every action's model-input encoding (as [`encode`](Self::encode)) into the
    /// columns `d..d + space.width()` of `inputs`, a column-major matrix with one row per
    /// action whose action columns are zero.
    ///
    /// # Panics
    /// If `inputs` is too short or an action does not fit `space`.
    fn encode_inputs<T: Float>(&self, space: &ActionSpace, d: usize, inputs: &mut [T]);

    /// Number of actions held.
    fn len(&self) -> usize {
        Self::count(self.rows())
    }
    /// Whether none is held.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// An empty column of the same kind (and, for vectors, width).
    fn empty_like(&self) -> Self {
        Self::select(self.rows(), &[])
    }
    /// Appends `other`'s action `i`.
    ///
    /// # Panics
    /// If `i` is out of range or the widths differ.
    fn push_from(&mut self, other: &Self, i: usize);
    /// Writes action `i`'s model-input encoding in `space` into `out` (its
    /// [`width`](ActionSpace::width) values): one-hot for an index, the values mapped
    /// from the box onto `[-1, 1]` for a vector.
    ///
    /// # Panics
    /// If `i` is out of range, or the action does not fit `space`.
    fn encode(&self, i: usize, space: &ActionSpace, out: &mut [Scalar]);
}

impl ActionColumn for Vec<usize> {
    type Policy = dyn Policy;
    fn act(
        policy: &dyn Policy,
        states: MatRef<'_, Scalar>,
        rngs: &mut [Rng],
        scratch: &mut PolicyScratch,
        out: &mut Self,
    ) -> Result<()> {
        out.resize(states.nrows(), 0);
        policy.act(states, rngs, scratch, out)
    }
    #[track_caller]
    fn encode_inputs<T: Float>(&self, _: &ActionSpace, d: usize, inputs: &mut [T]) {
        let m = self.as_slice().len();
        for (i, &a) in self.iter().enumerate() {
            inputs[(d + a) * m + i] = T::ONE;
        }
    }
    #[track_caller]
    fn push_from(&mut self, other: &Self, i: usize) {
        self.push(other[i]);
    }
    #[track_caller]
    fn encode(&self, i: usize, _: &ActionSpace, out: &mut [Scalar]) {
        out.fill(0.0);
        out[self[i]] = 1.0;
    }
}

impl ActionColumn for States {
    type Policy = dyn ContinuousPolicy;
    fn act(
        policy: &dyn ContinuousPolicy,
        states: MatRef<'_, Scalar>,
        rngs: &mut [Rng],
        scratch: &mut PolicyScratch,
        out: &mut Self,
    ) -> Result<()> {
        out.resize(states.nrows());
        policy.act(states, rngs, scratch, out.as_mut_slice())
    }
    #[track_caller]
    fn encode_inputs<T: Float>(&self, space: &ActionSpace, d: usize, inputs: &mut [T]) {
        let b = space
            .as_box()
            .expect("vector actions are checked against a box before models read them");
        let m = States::len(self);
        for (i, row) in self.rows().enumerate() {
            for (j, &v) in row.iter().enumerate() {
                inputs[(d + j) * m + i] = T::from_f64(b.scale(j, v));
            }
        }
    }
    #[track_caller]
    fn push_from(&mut self, other: &Self, i: usize) {
        self.push(other.row(i));
    }
    #[track_caller]
    fn encode(&self, i: usize, space: &ActionSpace, out: &mut [Scalar]) {
        let b = space
            .as_box()
            .expect("vector actions are checked against a box before models read them");
        for (j, (o, &v)) in out.iter_mut().zip(self.row(i)).enumerate() {
            *o = b.scale(j, v);
        }
    }
}

/// A set of logged transitions, stored by column; `A` holds the actions: indices by
/// default, [`States`] rows for continuous actions ([`ContinuousDataset`]).
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Dataset<A = Vec<usize>> {
    /// Episode id of each transition.
    pub episode: Vec<usize>,
    /// Step index within its episode.
    pub t: Vec<usize>,
    /// States, one per transition.
    pub states: States,
    /// Actions.
    pub actions: A,
    /// Rewards.
    pub rewards: Vec<Scalar>,
    /// Next states, one per transition.
    pub next_states: States,
    /// Whether the next state is terminal (the episode terminated there; a time limit's
    /// cut is not a termination). Written as the CSV's `done` column.
    pub terminated: Vec<bool>,
}

/// Logged transitions with continuous actions, one row of values per transition.
pub type ContinuousDataset = Dataset<States>;

/// One logged transition, as [`Dataset::push`] takes it; `A` is its action (an index by
/// default, a slice of values for continuous actions).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Transition<'a, A = usize> {
    /// Episode id.
    pub episode: usize,
    /// Step index within the episode.
    pub t: usize,
    /// State before the step.
    pub state: &'a [Scalar],
    /// Action taken.
    pub action: A,
    /// Reward received.
    pub reward: Scalar,
    /// State after the step.
    pub next_state: &'a [Scalar],
    /// Whether `next_state` is terminal.
    pub terminated: bool,
}

/// Table 4's statistics of a data set.
#[derive(Clone, Debug, PartialEq)]
pub struct DataSummary {
    /// Number of transitions.
    pub transitions: usize,
    /// Number of episodes.
    pub episodes: usize,
    /// Mean steps per episode.
    pub mean_steps: Scalar,
    /// Mean undiscounted return per episode.
    pub mean_return: Scalar,
    /// Share of transitions with each reward value, by increasing value.
    pub reward_shares: Vec<(Scalar, Scalar)>,
}

impl<A: ActionColumn> Dataset<A> {
    /// `n` distinct transitions' `(state, action)`, drawn without replacement from the
    /// stream `(seed, label)` (all of them, shuffled, when there are fewer): e.g. SSW's
    /// reference set (docs/method.md §9).
    pub fn draw(&self, n: usize, seed: u64, label: &str) -> QuerySet<A> {
        let mut idx: Vec<usize> = (0..self.len()).collect();
        idx.shuffle(&mut stream(seed, label));
        idx.truncate(n);
        QuerySet {
            states: self.states.select(&idx),
            actions: A::select(self.actions.rows(), &idx),
        }
    }

    /// An empty data set with this one's state width and kind of actions.
    pub fn empty_like(&self) -> Self {
        Dataset {
            episode: Vec::new(),
            t: Vec::new(),
            states: States::new(self.state_dim()),
            actions: self.actions.empty_like(),
            rewards: Vec::new(),
            next_states: States::new(self.state_dim()),
            terminated: Vec::new(),
        }
    }

    /// Width of a state.
    pub fn state_dim(&self) -> usize {
        self.states.width()
    }

    /// Number of transitions.
    pub fn len(&self) -> usize {
        self.actions.len()
    }

    /// Whether there are no transitions.
    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }

    /// State of transition `i`.
    pub fn state(&self, i: usize) -> &[Scalar] {
        self.states.row(i)
    }

    /// Next state of transition `i`.
    pub fn next_state(&self, i: usize) -> &[Scalar] {
        self.next_states.row(i)
    }

    /// Appends a transition whose action is entry `i` of `actions`.
    ///
    /// # Panics
    /// If a state does not have [`state_dim`](Self::state_dim) features, or `i` is not
    /// an entry of `actions`.
    #[track_caller]
    pub fn push_taking(&mut self, tr: Transition<'_, ()>, actions: &A, i: usize) {
        self.push_fields(&tr);
        self.actions.push_from(actions, i);
    }

    /// Appends every column of `tr` but the action (the caller pushes it).
    #[track_caller]
    fn push_fields<B>(&mut self, tr: &Transition<'_, B>) {
        self.episode.push(tr.episode);
        self.t.push(tr.t);
        self.states.push(tr.state);
        self.rewards.push(tr.reward);
        self.next_states.push(tr.next_state);
        self.terminated.push(tr.terminated);
    }

    /// Transition `i` without its action (what termination rules and splits read).
    pub fn step(&self, i: usize) -> Transition<'_, ()> {
        Transition {
            episode: self.episode[i],
            t: self.t[i],
            state: self.state(i),
            action: (),
            reward: self.rewards[i],
            next_state: self.next_state(i),
            terminated: self.terminated[i],
        }
    }

    /// Appends `other`'s transition `i` unchanged.
    pub fn push_copy(&mut self, other: &Self, i: usize) {
        self.push_row_of(other, i, other.episode[i]);
    }

    /// Appends `other`'s transition `i` as one of episode `episode`.
    fn push_row_of(&mut self, other: &Self, i: usize, episode: usize) {
        let tr = Transition {
            episode,
            ..other.step(i)
        };
        self.push_taking(tr, &other.actions, i);
    }

    /// The transitions of the episodes whose id passes `keep` (e.g. the last 20 for
    /// FQE's validation split).
    pub fn episodes_where(&self, keep: impl Fn(usize) -> bool) -> Self {
        let mut out = self.empty_like();
        for i in 0..self.len() {
            if keep(self.episode[i]) {
                out.push_row_of(self, i, self.episode[i]);
            }
        }
        out
    }

    /// At most `max_rows` transitions of whole episodes, for checks whose cost grows with
    /// the data: `None` when the data hold no more than that (use them all), else the
    /// episodes taken in an order shuffled by `rng` while they fit (always at least one),
    /// kept in the data's order with their ids. Episodes must be contiguous.
    pub fn episode_subsample(&self, max_rows: usize, rng: &mut Rng) -> Option<Self> {
        if self.len() <= max_rows {
            return None;
        }
        let mut starts: Vec<usize> = self.episode_starts().collect();
        starts.push(self.len());
        let mut order: Vec<usize> = (0..starts.len() - 1).collect();
        order.shuffle(rng);
        let mut keep = vec![false; order.len()];
        let mut rows = 0;
        for &e in &order {
            let len = starts[e + 1] - starts[e];
            if rows > 0 && rows + len > max_rows {
                continue;
            }
            keep[e] = true;
            rows += len;
        }
        let mut out = self.empty_like();
        for (e, _) in keep.iter().enumerate().filter(|(_, k)| **k) {
            for i in starts[e]..starts[e + 1] {
                out.push_copy(self, i);
            }
        }
        Some(out)
    }

    /// An episode-level bootstrap resample: as many episodes as the data hold, each drawn
    /// uniformly with replacement from `rng` and copied whole, renumbered `0, 1, ...` in
    /// draw order (a copy drawn twice is two episodes). The data's episodes must be
    /// contiguous, as collected and split data are.
    pub fn resample_episodes(&self, rng: &mut crate::seed::Rng) -> Self {
        let mut starts: Vec<usize> = self.episode_starts().collect();
        let n = starts.len();
        starts.push(self.len());
        let mut out = self.empty_like();
        for e in 0..n {
            let pick = rng.random_range(0..n);
            for r in starts[pick]..starts[pick + 1] {
                out.push_row_of(self, r, e);
            }
        }
        out
    }

    /// Row index of each episode's first transition, in order (episodes' rows are
    /// contiguous).
    pub fn episode_starts(&self) -> impl Iterator<Item = usize> + '_ {
        (0..self.len()).filter(|&r| r == 0 || self.episode[r] != self.episode[r - 1])
    }

    /// Number of distinct episodes.
    pub fn episode_count(&self) -> usize {
        self.episode_starts().count()
    }

    /// The Table 4 statistics.
    pub fn summary(&self) -> DataSummary {
        let episodes = self.episode_count();
        let mut counts: BTreeMap<u64, (Scalar, usize)> = BTreeMap::new();
        for &r in &self.rewards {
            // Order keys by value: map the float to a monotone integer.
            let bits = r.to_bits();
            let key = if r < 0.0 { !bits } else { bits | (1 << 63) };
            counts.entry(key).or_insert((r, 0)).1 += 1;
        }
        let n = self.len().max(1) as Scalar;
        let e = episodes.max(1) as Scalar;
        DataSummary {
            transitions: self.len(),
            episodes,
            mean_steps: self.len() as Scalar / e,
            mean_return: self.rewards.iter().sum::<Scalar>() / e,
            reward_shares: counts
                .values()
                .map(|&(r, c)| (r, c as Scalar / n))
                .collect(),
        }
    }
}

impl ContinuousDataset {
    /// An empty data set for states of width `state_dim` and actions of `action_dim`
    /// values.
    pub fn new_continuous(state_dim: usize, action_dim: usize) -> Self {
        Dataset {
            episode: Vec::new(),
            t: Vec::new(),
            states: States::new(state_dim),
            actions: States::new(action_dim),
            rewards: Vec::new(),
            next_states: States::new(state_dim),
            terminated: Vec::new(),
        }
    }

    /// Values per action.
    pub fn action_dim(&self) -> usize {
        self.actions.width()
    }

    /// Transition `i`.
    pub fn transition(&self, i: usize) -> Transition<'_, &[Scalar]> {
        Transition {
            episode: self.episode[i],
            t: self.t[i],
            state: self.state(i),
            action: self.actions.row(i),
            reward: self.rewards[i],
            next_state: self.next_state(i),
            terminated: self.terminated[i],
        }
    }

    /// Appends one transition.
    ///
    /// # Panics
    /// If a state or the action does not have the data set's width.
    #[track_caller]
    pub fn push(&mut self, tr: Transition<'_, &[Scalar]>) {
        assert_eq!(tr.action.len(), self.action_dim(), "action width");
        self.push_fields(&tr);
        self.actions.push(tr.action);
    }
}

impl Dataset {
    /// An empty data set for states of width `state_dim`.
    pub fn new(state_dim: usize) -> Self {
        Dataset {
            states: States::new(state_dim),
            next_states: States::new(state_dim),
            ..Dataset::default()
        }
    }

    /// Transition `i`.
    pub fn transition(&self, i: usize) -> Transition<'_> {
        Transition {
            episode: self.episode[i],
            t: self.t[i],
            state: self.state(i),
            action: self.actions[i],
            reward: self.rewards[i],
            next_state: self.next_state(i),
            terminated: self.terminated[i],
        }
    }

    /// Appends one transition.
    ///
    /// # Panics
    /// If a state does not have [`state_dim`](Self::state_dim) features.
    #[track_caller]
    pub fn push(&mut self, tr: Transition<'_>) {
        self.push_fields(&tr);
        self.actions.push(tr.action);
    }

    /// The data set as CSV text (see the [module documentation](self)).
    pub fn to_csv(&self) -> String {
        let d = self.state_dim();
        let mut out = String::with_capacity(self.len() * (24 * (2 * d + 4)));
        out.push_str("episode,t");
        for j in 0..d {
            let _ = write!(out, ",s{j}");
        }
        out.push_str(",action,reward");
        for j in 0..d {
            let _ = write!(out, ",next_s{j}");
        }
        out.push_str(",done\n");
        for i in 0..self.len() {
            let _ = write!(out, "{},{}", self.episode[i], self.t[i]);
            for v in self.state(i) {
                let _ = write!(out, ",{v}");
            }
            let _ = write!(out, ",{},{}", self.actions[i], self.rewards[i]);
            for v in self.next_state(i) {
                let _ = write!(out, ",{v}");
            }
            let _ = writeln!(out, ",{}", self.terminated[i]);
        }
        out
    }

    /// Parses CSV text; `source` names it in errors. The state width comes from the
    /// header; `n_actions`, when given, bounds the actions.
    pub fn from_csv(text: &str, source: &str, n_actions: Option<usize>) -> Result<Self> {
        Ok(Self::from_csv_lines(text, source, n_actions)?.data)
    }

    /// [`from_csv`](Self::from_csv), also returning the line number of every row and,
    /// for a log with `terminated` and `truncated` columns, each row's `truncated` flag
    /// (`done` is `terminated`).
    pub(crate) fn from_csv_lines(
        text: &str,
        source: &str,
        n_actions: Option<usize>,
    ) -> Result<CsvRows> {
        let mut lines = text.lines().enumerate();
        let header = csv_header_line(&mut lines, source)?;
        let (expected, flags) =
            csv_header(header).map_err(|reason| log::parse_err(source, 1, reason))?;
        let d = (expected.len() - 4 - flags.columns()) / 2;
        let mut rows = CsvRows::new(Dataset::new(d), flags, &expected);
        let mut state = vec![0.0; d];
        let mut next = vec![0.0; d];
        for (ln, line) in lines {
            let Some(row) = CsvLine::read(line, ln + 1, &expected, source)? else {
                continue;
            };
            let (episode, t, action, reward) = row.transition(n_actions, &mut state, &mut next)?;
            let done = row.flag(4 + 2 * d)?;
            if flags == EndFlags::TerminatedTruncated {
                rows.truncated.push(row.flag(5 + 2 * d)?);
            }
            rows.push_propensity(&row)?;
            rows.data.push(Transition {
                episode,
                t,
                state: &state,
                action,
                reward,
                next_state: &next,
                terminated: done,
            });
            rows.lines.push(row.number);
        }
        Ok(rows)
    }

    /// Writes the CSV form to `path` atomically (a temporary file, then a rename).
    pub fn save_csv(&self, path: &Path) -> Result<()> {
        write_atomic(path, self.to_csv().as_bytes())
    }

    /// Reads a CSV file written by [`save_csv`](Self::save_csv) (or by hand).
    pub fn load_csv(path: &Path, n_actions: Option<usize>) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|source| Error::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_csv(&text, &path.display().to_string(), n_actions)
    }
}

pub mod action_table;
pub mod arrays;
pub mod behavior;
pub mod continuous_log;
mod csv;
pub use csv::EndFlags;
use csv::csv_header;
pub(crate) use csv::{CsvLine, CsvRows, csv_header_line, csv_header_with};
pub mod log;
mod log_file;
#[cfg(feature = "npz")]
pub mod npz;
#[cfg(feature = "json")]
pub mod policy_file;
#[cfg(feature = "npz")]
pub mod policy_npz;
pub mod query_file;

/// Records `episodes` episodes of `policy` on `env` (docs/method.md §5): episode `i`
/// draws from the stream `(seed, "<label>/<i>")`; results do not depend on the thread
/// count.
pub fn collect(
    env: &dyn Environment,
    policy: &dyn Policy,
    episodes: usize,
    seed: u64,
    label: &str,
) -> Result<Dataset> {
    let outcomes = recorded_episodes(env, policy, episodes, seed, label)?;
    let mut data = Dataset::new(env.state_dim());
    for (e, o) in outcomes.iter().enumerate() {
        for (t, s) in o.trajectory.iter().enumerate() {
            data.push(Transition {
                episode: e,
                t,
                state: &s.state,
                action: s.action,
                reward: s.reward,
                next_state: &s.next_state,
                terminated: s.done,
            });
        }
    }
    Ok(data)
}

/// The states visited by a few episodes (the first state included), one batch per
/// episode, for trajectory figures.
pub fn trajectories(
    env: &dyn Environment,
    policy: &dyn Policy,
    episodes: usize,
    seed: u64,
    label: &str,
) -> Result<Vec<States>> {
    let outcomes = recorded_episodes(env, policy, episodes, seed, label)?;
    Ok(outcomes
        .into_iter()
        .map(|o| {
            let mut states = States::with_capacity(env.state_dim(), o.trajectory.len() + 1);
            if let Some(first) = o.trajectory.first() {
                states.push(&first.state);
            }
            for s in &o.trajectory {
                states.push(&s.next_state);
            }
            states
        })
        .collect())
}

/// `episodes` recorded episodes from reset (discount 0.99, unused by the callers).
fn recorded_episodes(
    env: &dyn Environment,
    policy: &dyn Policy,
    episodes: usize,
    seed: u64,
    label: &str,
) -> Result<Vec<EpisodeOutcome>> {
    run_episodes(&EpisodeRequest {
        env,
        policy,
        starts: Starts::Reset(episodes),
        gamma: 0.99,
        streams: Streams::new(seed, label),
        record: true,
    })
}
