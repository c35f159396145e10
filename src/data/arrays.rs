//! Logs given as arrays, one row per transition, the way offline-RL data sets hold them:
//! D4RL's `observations, actions, rewards, terminals, timeouts` (with optional
//! `next_observations`), Minari's `observations, actions, rewards, terminations,
//! truncations`, and d3rlpy's `MDPDataset`, which takes the same arrays. [`LogArrays`]
//! turns them into a [`Log`] that is checked like a CSV log; reading them from a NumPy
//! archive is [`super::npz`]'s job (the `npz` feature), so the lean library can take
//! arrays a caller already has.
//!
//! Episodes end at a row whose termination or truncation flag is set (and at the last
//! row). Each episode is numbered in order, its steps from `t = 0`. The next state of a
//! row comes from one of two layouts of `observations`:
//!
//! - **transition layout** (D4RL, d3rlpy): one observation per transition. The next
//!   state is `next_observations[i]` when given, otherwise the following row of the same
//!   episode. The last row of an episode then has no next state: a truncated episode's
//!   last row is dropped and reported (its next state is not in the arrays, and guessing
//!   one would put a wrong transition into every model); a terminated episode's last row
//!   is an error, since dropping it would silently turn the termination into a cut.
//! - **episode layout** (Minari's episode buffers, concatenated): each episode's
//!   observations followed by its final one, so `observations` has one row more per
//!   episode than there are transitions. Every next state is known.

use super::behavior::Propensities;
use super::log::{EpisodeEnds, Log, LogOrigin};
use super::{Dataset, EndFlags, Transition};
use crate::states::States;
use crate::{Error, Result, Scalar};

/// Which names a log's arrays carry (for messages).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ArrayNames {
    /// D4RL's `terminals` and `timeouts`.
    #[default]
    D4rl,
    /// Minari's (and Gymnasium's) `terminations` and `truncations`.
    Minari,
}

impl ArrayNames {
    /// Name of the termination flags.
    pub fn terminations(self) -> &'static str {
        match self {
            ArrayNames::D4rl => "terminals",
            ArrayNames::Minari => "terminations",
        }
    }

    /// Name of the truncation flags.
    pub fn truncations(self) -> &'static str {
        match self {
            ArrayNames::D4rl => "timeouts",
            ArrayNames::Minari => "truncations",
        }
    }
}

/// A log as arrays (see the [module documentation](self)); `A` holds the actions
/// (indices by default, [`States`] rows for continuous actions).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LogArrays<A = Vec<usize>> {
    /// Features per observation.
    pub state_dim: usize,
    /// Observations, row-major: one row per transition (transition layout) or one more
    /// per episode (episode layout).
    pub observations: Vec<Scalar>,
    /// Next observations, row-major, one row per transition (transition layout only).
    pub next_observations: Option<Vec<Scalar>>,
    /// Actions, one per transition.
    pub actions: A,
    /// Rewards, one per transition.
    pub rewards: Vec<Scalar>,
    /// Whether each transition's next state is terminal.
    pub terminations: Vec<bool>,
    /// Whether the episode was cut after each transition (a time limit, the end of
    /// logging) in a state that is not terminal.
    pub truncations: Vec<bool>,
    /// The names the arrays came with (for messages).
    pub names: ArrayNames,
    /// The behavior's propensity of each transition's action, when given (an array
    /// named as [`super::behavior`] says).
    pub behavior: Option<Propensities>,
}

/// Where each transition's states sit in the arrays.
struct Layout {
    /// Row of `observations` holding each transition's state.
    state_rows: Vec<usize>,
    /// Row of `next_array` holding its next state (`None`: not in the arrays).
    next_rows: Vec<Option<usize>>,
    /// `observations` or `next_observations`.
    next_array: &'static str,
}

/// The transitions assembled from the arrays, with where each came from.
struct Transitions<A> {
    data: Dataset<A>,
    lines: Vec<usize>,
    truncated: Vec<bool>,
    state_rows: Vec<usize>,
    next_rows: Vec<usize>,
    dropped: usize,
}

impl<A: super::log::LogActions> LogArrays<A> {
    fn err(&self, source: &str, location: String, reason: impl Into<String>) -> Error {
        Error::Parse {
            path: source.to_string(),
            location,
            reason: reason.into(),
        }
    }

    fn observation_rows(&self, values: &[Scalar]) -> usize {
        values.len() / self.state_dim.max(1)
    }

    /// Array lengths agree with the actions' and widths with `state_dim`.
    fn check_lengths(&self, source: &str) -> Result<()> {
        let n = self.actions.len();
        if n == 0 {
            return Err(self.err(source, "array actions".into(), "no transitions"));
        }
        if self.state_dim == 0 {
            return Err(self.err(
                source,
                "array observations".into(),
                "observations need at least one feature",
            ));
        }
        let lengths = [
            ("rewards", self.rewards.len()),
            (self.names.terminations(), self.terminations.len()),
            (self.names.truncations(), self.truncations.len()),
        ];
        let propensities = self
            .behavior
            .as_ref()
            .map(|b| (b.column.name(), b.values.len()));
        for (name, len) in lengths.into_iter().chain(propensities) {
            if len != n {
                return Err(self.err(
                    source,
                    format!("array {name}"),
                    format!("{len} rows, but actions has {n}"),
                ));
            }
        }
        let arrays = [
            ("observations", Some(&self.observations)),
            ("next_observations", self.next_observations.as_ref()),
        ];
        for (name, values) in arrays {
            if let Some(v) = values
                && !v.len().is_multiple_of(self.state_dim)
            {
                return Err(self.err(
                    source,
                    format!("array {name}"),
                    format!("{} values do not form rows of {}", v.len(), self.state_dim),
                ));
            }
        }
        Ok(())
    }

    /// Every observation, next observation and reward finite.
    fn check_finite(&self, source: &str) -> Result<()> {
        let d = self.state_dim;
        let arrays = [
            ("observations", Some(&self.observations)),
            ("next_observations", self.next_observations.as_ref()),
        ];
        for (name, values) in arrays {
            let Some(values) = values else { continue };
            if let Some(k) = values.iter().position(|v| !v.is_finite()) {
                return Err(self.err(
                    source,
                    format!("array {name}, index [{}, {}]", k / d, k % d),
                    format!("expected a finite number, got {}", values[k]),
                ));
            }
        }
        if let Some(i) = self.rewards.iter().position(|v| !v.is_finite()) {
            return Err(self.err(
                source,
                format!("array rewards, index {i}"),
                format!("expected a finite number, got {}", self.rewards[i]),
            ));
        }
        Ok(())
    }

    /// Whether row `i` ends its episode.
    fn ends_episode(&self, i: usize) -> bool {
        self.terminations[i] || self.truncations[i] || i + 1 == self.actions.len()
    }

    /// Where each transition's state and next state are (see the module documentation).
    fn layout(&self, source: &str) -> Result<Layout> {
        let n = self.actions.len();
        let episodes = (0..n).filter(|&i| self.ends_episode(i)).count();
        let rows = self.observation_rows(&self.observations);
        if let Some(next) = &self.next_observations {
            let next_rows = self.observation_rows(next);
            if rows != n || next_rows != n {
                return Err(self.err(
                    source,
                    "arrays observations, next_observations".into(),
                    format!(
                        "{rows} and {next_rows} rows; with next_observations both need one \
                         row per transition ({n})"
                    ),
                ));
            }
            return Ok(Layout {
                state_rows: (0..n).collect(),
                next_rows: (0..n).map(Some).collect(),
                next_array: "next_observations",
            });
        }
        if rows == n + episodes {
            let (mut state_rows, mut next_rows) = (Vec::with_capacity(n), Vec::with_capacity(n));
            let mut k = 0;
            for i in 0..n {
                state_rows.push(k);
                next_rows.push(Some(k + 1));
                k += if self.ends_episode(i) { 2 } else { 1 };
            }
            return Ok(Layout {
                state_rows,
                next_rows,
                next_array: "observations",
            });
        }
        if rows != n {
            return Err(self.err(
                source,
                "array observations".into(),
                format!(
                    "{rows} rows; expected {n} (one per transition) or {} (one per \
                     transition plus each of the {episodes} episodes' final observation)",
                    n + episodes
                ),
            ));
        }
        let next_rows = (0..n)
            .map(|i| (!self.ends_episode(i)).then_some(i + 1))
            .collect();
        Ok(Layout {
            state_rows: (0..n).collect(),
            next_rows,
            next_array: "observations",
        })
    }

    /// The log these arrays hold, not yet [checked](Log::check) against a task. `source`
    /// names the arrays in errors and warnings.
    ///
    /// # Errors
    /// [`Error::Parse`] naming the array (and the index) when lengths disagree, a value
    /// is not finite, the observations fit neither layout, or a terminated episode's
    /// last transition has no next state.
    pub fn into_log(self, source: &str) -> Result<Log<A>> {
        self.check_lengths(source)?;
        self.check_finite(source)?;
        let layout = self.layout(source)?;
        let rows = self.transitions(&layout, source)?;
        if rows.data.is_empty() {
            return Err(self.err(
                source,
                "array observations".into(),
                "no transition has a next state (one-step episodes without next_observations)",
            ));
        }
        let mut read_warnings = Vec::new();
        if rows.dropped > 0 {
            read_warnings.push(format!(
                "{source}: dropped the last transition of {} truncated episode(s): \
                 the arrays hold no next state for it (add next_observations, or give \
                 observations each episode's final observation, to keep them)",
                rows.dropped
            ));
        }
        let behavior = self.behavior.as_ref().map(|b| b.select(&rows.lines));
        Ok(Log {
            behavior,
            data: rows.data,
            lines: rows.lines,
            source: source.to_string(),
            flags: EndFlags::TerminatedTruncated,
            truncated: rows.truncated,
            ends: EpisodeEnds::default(),
            origin: LogOrigin::Arrays {
                state_rows: rows.state_rows,
                next_rows: rows.next_rows,
                next_array: layout.next_array,
            },
            read_warnings,
        })
    }

    /// The transitions in `layout`, numbered into episodes, and how many truncated
    /// episodes' last rows had no next state.
    fn transitions(&self, layout: &Layout, source: &str) -> Result<Transitions<A>> {
        let d = self.state_dim;
        let next_values = self
            .next_observations
            .as_ref()
            .unwrap_or(&self.observations);
        let row_of = |values: &[Scalar], k: usize| values[k * d..(k + 1) * d].to_vec();
        let mut rows = Transitions {
            data: Dataset {
                states: States::new(d),
                actions: self.actions.empty_like(),
                next_states: States::new(d),
                episode: Vec::new(),
                t: Vec::new(),
                rewards: Vec::new(),
                terminated: Vec::new(),
            },
            lines: Vec::new(),
            truncated: Vec::new(),
            state_rows: Vec::new(),
            next_rows: Vec::new(),
            dropped: 0,
        };
        let (mut episode, mut t) = (0, 0);
        for i in 0..self.actions.len() {
            match layout.next_rows[i] {
                Some(k) => {
                    let state = row_of(&self.observations, layout.state_rows[i]);
                    let next = row_of(next_values, k);
                    rows.data.push_taking(
                        Transition {
                            episode,
                            t,
                            state: &state,
                            action: (),
                            reward: self.rewards[i],
                            next_state: &next,
                            terminated: self.terminations[i],
                        },
                        &self.actions,
                        i,
                    );
                    rows.lines.push(i);
                    rows.truncated
                        .push(self.truncations[i] && !self.terminations[i]);
                    rows.state_rows.push(layout.state_rows[i]);
                    rows.next_rows.push(k);
                }
                None if self.terminations[i] => {
                    return Err(self.err(
                        source,
                        format!("array {}, index {i}", self.names.terminations()),
                        "this transition ends its episode in a terminal state, but the \
                         arrays hold no next state for it: add next_observations, or give \
                         observations each episode's final observation (Minari's layout)",
                    ));
                }
                None => {
                    rows.dropped += 1;
                    // The row before now ends the episode, cut in a state that is not
                    // terminal.
                    if rows.data.episode.last() == Some(&episode)
                        && let Some(last) = rows.truncated.last_mut()
                    {
                        *last = true;
                    }
                }
            }
            t += 1;
            if self.ends_episode(i) {
                if rows.data.episode.last() == Some(&episode) {
                    episode += 1;
                }
                t = 0;
            }
        }
        Ok(rows)
    }
}
