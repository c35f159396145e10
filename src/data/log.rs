//! Users' logged transitions: reading them in either format (the transition CSV of
//! [`Dataset::to_csv`] or JSON lines) and checking them against the declared task before
//! anything is fitted. Every error names the file, the line, the field and what was
//! expected.
//!
//! A JSON-lines log holds one object per line:
//!
//! ```text
//! {"episode": 0, "t": 0, "state": [0.41, 0.12, 0], "action": 2, "reward": -1,
//!  "next_state": [0.411, 0.121, 1], "done": false}
//! ```
//!
//! (on one line). Instead of `done`, a record (or a CSV header) may carry Gymnasium's
//! (>= 0.26) and Minari's pair `"terminated"` and `"truncated"`:
//!
//! - `terminated`: the episode ended because its next state is terminal (a failure, a
//!   goal): its value there is 0, and FQE's target is the reward alone.
//! - `truncated`: the episode was cut (a time limit, the end of logging) in a state that
//!   is not terminal: FQE bootstraps, `r + gamma V(s')`, and a learned termination model
//!   counts the step as one that did not end. A row with both is terminated. An episode
//!   whose last row has neither flag is read as truncated.
//! - `done` alone means terminated, except on a task without a time feature where
//!   `done` on the step that reaches the spec's horizon (`t + 1 = horizon`) is read as
//!   the time limit's cut (truncated), as Gymnasium's `TimeLimit` wrapper set `done`
//!   before 0.26. On a task with a time feature the state itself says the horizon is
//!   reached, so `done` there is terminal in either reading.
//!
//! Checks: at least one transition; every episode's rows contiguous, starting at `t = 0`
//! and without gaps in `t`; `done` (or `terminated`, `truncated`) only on an episode's
//! last row;
//! actions in `0..n_actions`; state widths equal to the task's; every state and next
//! state within the declared bounds (or, when asked, clamped into them with a warning).

use serde::{Deserialize, Serialize};

use super::Dataset;
pub use super::EndFlags;
#[cfg(feature = "json")]
use super::Transition;
use super::behavior::Propensities;
#[cfg(feature = "json")]
use crate::Scalar;
use crate::env::Task;
use crate::{Error, Result};

/// A parsed log with the line number of each row (for messages); `A` holds its actions
/// (indices by default, [`States`](crate::states::States) rows for continuous actions:
/// [`super::continuous_log`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Log<A = Vec<usize>> {
    /// The transitions; `done` is "terminated" (see the [module documentation](self)).
    pub data: Dataset<A>,
    /// Line of the file each row came from (for a log read from arrays, the row's index
    /// in them).
    pub lines: Vec<usize>,
    /// Name of the file (for messages).
    pub source: String,
    /// How the file marks episode ends.
    pub flags: EndFlags,
    /// Each row's `truncated` flag (empty for a log with `done` alone).
    pub truncated: Vec<bool>,
    /// How the episodes end, once [checked](Self::check) (all zero before).
    pub ends: EpisodeEnds,
    /// Whether rows came from a text file's lines or from arrays (for messages).
    pub origin: LogOrigin,
    /// Warnings from reading (e.g. transitions the arrays could not complete), passed on
    /// by [`check`](Self::check).
    pub read_warnings: Vec<String>,
    /// The behavior policy's propensity of each row's action, when the log carries them
    /// ([`super::behavior`]); checked by [`check`](Self::check).
    pub behavior: Option<Propensities>,
}

/// Where a log's rows came from, so that messages point at them.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub enum LogOrigin {
    /// Lines of a CSV or JSON-lines file ([`Log::lines`] holds line numbers).
    #[default]
    Lines,
    /// Rows of arrays ([`Log::lines`] holds each transition's index in `actions`).
    Arrays {
        /// Row of `observations` holding each transition's state.
        state_rows: Vec<usize>,
        /// Row of `next_array` holding each transition's next state.
        next_rows: Vec<usize>,
        /// `observations` or `next_observations`.
        next_array: &'static str,
    },
}

/// A field of one row, for messages.
#[derive(Clone, Copy)]
pub(super) enum Field {
    /// The action; for continuous actions, its dimension.
    Action(Option<usize>),
    State(usize),
    Next(usize),
}

/// A log's actions as [`Log::check`] checks them against the task.
pub trait LogActions: super::ActionColumn {
    /// Whether a task's action space is the kind these actions are; else why not.
    ///
    /// # Errors
    /// A message saying what the spec declares and what the log holds.
    fn fits(&self, task: &dyn Task) -> std::result::Result<(), String>;

    /// Checks action `row` (after [`fits`](Self::fits)): `Ok(None)` when it fits,
    /// `Ok(Some(j))` when dimension `j` lay outside the bounds and `clamp` clamped it
    /// (the first such), `Err((dimension, reason))` otherwise.
    ///
    /// # Errors
    /// The action's dimension (continuous) and what is wrong.
    fn check_row(
        &mut self,
        row: usize,
        task: &dyn Task,
        clamp: bool,
    ) -> std::result::Result<Option<usize>, (Option<usize>, String)>;
}

impl LogActions for Vec<usize> {
    fn fits(&self, task: &dyn Task) -> std::result::Result<(), String> {
        match task.action_space() {
            crate::env::ActionSpace::Discrete(_) => Ok(()),
            crate::env::ActionSpace::Box(b) => Err(format!(
                "the log's actions are indices, but the task spec declares a box of {} \
                 continuous dimension(s): write them as columns a0..a{} (arrays: float \
                 actions of shape n x {})",
                b.dim(),
                b.dim() - 1,
                b.dim()
            )),
        }
    }

    fn check_row(
        &mut self,
        row: usize,
        task: &dyn Task,
        _: bool,
    ) -> std::result::Result<Option<usize>, (Option<usize>, String)> {
        let action = self[row];
        if action >= task.n_actions() {
            return Err((
                None,
                format!("{action} is out of range 0..{}", task.n_actions()),
            ));
        }
        Ok(None)
    }
}

/// How a checked log's episodes end.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct EpisodeEnds {
    /// Episodes whose last step terminated.
    pub terminated: usize,
    /// Episodes cut in a state that is not terminal (truncated, or without a flag).
    pub truncated: usize,
    /// Of those, episodes whose `done` at the spec's horizon was read as a cut (a log
    /// with `done` alone, on a task without a time feature).
    pub done_at_horizon_read_as_truncated: usize,
}

/// What checking a log against its task changed.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LogReport {
    /// Values clamped into the declared bounds.
    pub clamped: usize,
    /// How the episodes end.
    pub ends: EpisodeEnds,
    /// Human-readable warnings (empty when nothing was changed).
    pub warnings: Vec<String>,
}

pub(super) fn parse_err(source: &str, line: usize, reason: impl Into<String>) -> Error {
    Error::Parse {
        path: source.to_string(),
        location: format!("line {line}"),
        reason: reason.into(),
    }
}

/// `bytes` as UTF-8 text, or an error naming `source` and the line of the first bad
/// byte (shared by every parser of user input).
pub fn utf8_text<'a>(bytes: &'a [u8], source: &str) -> Result<&'a str> {
    std::str::from_utf8(bytes).map_err(|e| {
        let line = 1 + bytes[..e.valid_up_to()]
            .iter()
            .filter(|&&b| b == b'\n')
            .count();
        parse_err(
            source,
            line,
            format!("not UTF-8 text (byte {})", e.valid_up_to()),
        )
    })
}

impl Log {
    /// Parses a log from bytes: JSON lines when the first non-blank byte is `{`, the
    /// transition CSV otherwise. `n_actions` bounds the actions.
    pub fn parse(bytes: &[u8], source: &str, n_actions: usize) -> Result<Self> {
        let text = utf8_text(bytes, source)?;
        let first = text.trim_start().as_bytes().first().copied();
        let rows = match first {
            None => return Err(parse_err(source, 1, "empty file: expected transitions")),
            Some(b'{') => parse_jsonl(text, source, n_actions)?,
            Some(_) => Dataset::from_csv_lines(text, source, Some(n_actions))?,
        };
        let super::CsvRows {
            data,
            lines,
            flags,
            truncated,
            behavior,
        } = rows;
        if data.is_empty() {
            return Err(parse_err(
                source,
                lines.last().copied().unwrap_or(1),
                "no transitions after the header",
            ));
        }
        Ok(Log {
            data,
            lines,
            source: source.to_string(),
            flags,
            truncated,
            ends: EpisodeEnds::default(),
            origin: LogOrigin::Lines,
            read_warnings: Vec::new(),
            behavior,
        })
    }
}

impl<A: LogActions> Log<A> {
    /// Where row `row` is, for messages: `line 12`, or `index 11` for arrays.
    pub(super) fn location(&self, row: usize) -> String {
        match self.origin {
            LogOrigin::Lines => format!("line {}", self.lines[row]),
            LogOrigin::Arrays { .. } => format!("index {}", self.lines[row]),
        }
    }

    /// The name of a row's field, for messages: `field s1`, or `observations[11, 1]`.
    pub(super) fn field(&self, row: usize, field: Field) -> String {
        match (&self.origin, field) {
            (LogOrigin::Lines, Field::Action(None)) => "field action".into(),
            (LogOrigin::Lines, Field::Action(Some(j))) => format!("field a{j}"),
            (LogOrigin::Lines, Field::State(j)) => format!("field s{j}"),
            (LogOrigin::Lines, Field::Next(j)) => format!("field next_s{j}"),
            (LogOrigin::Arrays { .. }, Field::Action(None)) => {
                format!("actions[{}]", self.lines[row])
            }
            (LogOrigin::Arrays { .. }, Field::Action(Some(j))) => {
                format!("actions[{}, {j}]", self.lines[row])
            }
            (LogOrigin::Arrays { state_rows, .. }, Field::State(j)) => {
                format!("observations[{}, {j}]", state_rows[row])
            }
            (
                LogOrigin::Arrays {
                    next_rows,
                    next_array,
                    ..
                },
                Field::Next(j),
            ) => format!("{next_array}[{}, {j}]", next_rows[row]),
        }
    }

    pub(super) fn at(&self, row: usize, reason: impl Into<String>) -> Error {
        Error::Parse {
            path: self.source.clone(),
            location: self.location(row),
            reason: reason.into(),
        }
    }

    /// Checks the log against `task` (see the [module documentation](self)). States
    /// outside the declared bounds are an error, or with `clamp` are clamped into them
    /// and reported in the returned warnings.
    pub fn check(&mut self, task: &dyn Task, clamp: bool) -> Result<LogReport> {
        self.check_clamping(task, clamp, false)
    }

    /// [`check`](Self::check) with continuous actions outside the task's box clamped
    /// into it (`clamp_actions`, reported in the warnings) instead of refused.
    ///
    /// # Errors
    /// As [`check`](Self::check).
    pub fn check_clamping(
        &mut self,
        task: &dyn Task,
        clamp: bool,
        clamp_actions: bool,
    ) -> Result<LogReport> {
        let d = task.state_dim();
        self.data
            .actions
            .fits(task)
            .map_err(|reason| self.at(0, reason))?;
        if self.data.state_dim() != d {
            return Err(self.at(
                0,
                format!(
                    "states have {} features, the task spec declares {d}",
                    self.data.state_dim()
                ),
            ));
        }
        self.check_episodes()?;
        self.check_propensities(task)?;
        self.ends = self.read_ends(task);
        let mut report = LogReport {
            ends: self.ends.clone(),
            warnings: self.read_warnings.clone(),
            ..LogReport::default()
        };
        let mut first_clamp: Option<(usize, Field)> = None;
        let (mut actions_clamped, mut first_action_clamp) = (0, None);
        for row in 0..self.data.len() {
            match self.data.actions.check_row(row, task, clamp_actions) {
                Ok(None) => {}
                Ok(Some(j)) => {
                    actions_clamped += 1;
                    first_action_clamp.get_or_insert((row, Field::Action(Some(j))));
                }
                Err((j, why)) => {
                    let reason = format!("{}: {why}", self.field(row, Field::Action(j)));
                    return Err(self.at(row, reason));
                }
            }
            if let Some(field) = self.check_states(row, task, clamp, &mut report.clamped)? {
                first_clamp.get_or_insert((row, field));
            }
        }
        if let Some((row, field)) = first_clamp {
            report.warnings.push(format!(
                "{}: clamped {} value(s) into the declared bounds, the first at {}, {}",
                self.source,
                report.clamped,
                self.location(row),
                self.field(row, field)
            ));
        }
        if let Some((row, field)) = first_action_clamp {
            report.warnings.push(format!(
                "{}: clamped {actions_clamped} action(s) into the declared action bounds, the \
                 first at {}, {}",
                self.source,
                self.location(row),
                self.field(row, field)
            ));
        }
        Ok(report)
    }

    /// The propensities, if any, each valid for the task's kind of actions
    /// ([`super::behavior`]).
    fn check_propensities(&self, task: &dyn Task) -> Result<()> {
        let Some(b) = &self.behavior else {
            return Ok(());
        };
        let discrete = task.action_space().as_box().is_none();
        match b.first_invalid(discrete) {
            None => Ok(()),
            Some((row, why)) => {
                let field = match self.origin {
                    LogOrigin::Lines => format!("field {}", b.column.name()),
                    LogOrigin::Arrays { .. } => {
                        format!("{}[{}]", b.column.name(), self.lines[row])
                    }
                };
                Err(self.at(row, format!("{field}: {why}")))
            }
        }
    }

    /// Row `row`'s state and next state against the task's bounds: an error for a value
    /// outside them, or with `clamp` the value clamped (counted in `clamped`); returns
    /// the first clamped field.
    fn check_states(
        &mut self,
        row: usize,
        task: &dyn Task,
        clamp: bool,
        clamped: &mut usize,
    ) -> Result<Option<Field>> {
        let (d, lo, hi) = (task.state_dim(), task.lower(), task.upper());
        let mut first = None;
        let span = row * d..(row + 1) * d;
        for next in [false, true] {
            for j in 0..d {
                let values = match next {
                    false => &mut self.data.states,
                    true => &mut self.data.next_states,
                };
                let v = values.as_slice()[span.start + j];
                if v >= lo[j] && v <= hi[j] {
                    continue;
                }
                let field = if next {
                    Field::Next(j)
                } else {
                    Field::State(j)
                };
                if !clamp {
                    let reason = format!(
                        "{}: {v} lies outside the declared bounds [{}, {}] \
                         (widen them in the spec, or pass --clamp-states to clamp)",
                        self.field(row, field),
                        lo[j],
                        hi[j]
                    );
                    return Err(self.at(row, reason));
                }
                values.as_mut_slice()[span.start + j] = v.clamp(lo[j], hi[j]);
                *clamped += 1;
                first.get_or_insert(field);
            }
        }
        Ok(first)
    }

    /// Reads `done` at the horizon of a task without a time feature as a cut (a log with
    /// `done` alone; see the [module documentation](self)) and counts how the episodes
    /// end. Call after [`check_episodes`](Self::check_episodes).
    fn read_ends(&mut self, task: &dyn Task) -> EpisodeEnds {
        let mut ends = EpisodeEnds::default();
        let n = self.data.len();
        for row in 0..n {
            let last = row + 1 == n || self.data.episode[row + 1] != self.data.episode[row];
            if !last {
                continue;
            }
            let at_horizon = self.data.t[row] + 1 == task.horizon();
            if self.flags == EndFlags::Done
                && task.time_feature().is_none()
                && at_horizon
                && self.data.terminated[row]
            {
                self.data.terminated[row] = false;
                ends.done_at_horizon_read_as_truncated += 1;
            }
            if self.data.terminated[row] {
                ends.terminated += 1;
            } else {
                ends.truncated += 1;
            }
        }
        ends
    }

    /// Episodes contiguous, from `t = 0`, without gaps, end flags only last.
    fn check_episodes(&self) -> Result<()> {
        let data = &self.data;
        let mut seen = std::collections::HashSet::new();
        for row in 0..data.len() {
            let (e, t) = (data.episode[row], data.t[row]);
            let continues = row > 0 && data.episode[row - 1] == e;
            if continues {
                let flag = if data.terminated[row - 1] {
                    Some(match self.flags {
                        EndFlags::Done => "its terminal transition (done",
                        EndFlags::TerminatedTruncated => "its terminal transition (terminated",
                    })
                } else {
                    self.truncated
                        .get(row - 1)
                        .copied()
                        .unwrap_or(false)
                        .then_some("its cut (truncated")
                };
                if let Some(flag) = flag {
                    return Err(self.at(
                        row,
                        format!(
                            "episode {e} continues after {flag} = true at line {})",
                            self.lines[row - 1]
                        ),
                    ));
                }
                let want = data.t[row - 1] + 1;
                if t != want {
                    return Err(self.at(
                        row,
                        format!(
                            "field t: episode {e} jumps from t = {} to t = {t}, expected {want}",
                            want - 1
                        ),
                    ));
                }
            } else {
                if !seen.insert(e) {
                    return Err(self.at(
                        row,
                        format!("field episode: episode {e} appears again after other episodes; keep its rows together"),
                    ));
                }
                if t != 0 {
                    return Err(self.at(
                        row,
                        format!("field t: episode {e} starts at t = {t}, expected 0 (whole episodes are needed)"),
                    ));
                }
            }
        }
        Ok(())
    }

    /// Renumbers the episodes `0, 1, ...` in order of appearance (the splits of FQE and
    /// the model-based method address episodes by id). Call after [`check`](Self::check).
    pub fn renumber_episodes(&mut self) {
        let mut id = 0;
        for row in 0..self.data.len() {
            if row > 0 && self.data.episode[row] != self.data.episode[row - 1] {
                id += 1;
            }
            self.data.episode[row] = id;
        }
    }

    /// Row indices of each episode's first transition (its initial state).
    pub fn initial_rows(&self) -> Vec<usize> {
        self.data.episode_starts().collect()
    }
}

/// One JSON-lines record; `A` is its action (an index, or a vector for continuous
/// actions).
#[cfg(feature = "json")]
#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct Record<A = usize> {
    pub(super) episode: usize,
    pub(super) t: usize,
    pub(super) state: Vec<Scalar>,
    pub(super) action: A,
    pub(super) reward: Scalar,
    pub(super) next_state: Vec<Scalar>,
    #[serde(default)]
    pub(super) done: Option<bool>,
    #[serde(default)]
    pub(super) terminated: Option<bool>,
    #[serde(default)]
    pub(super) truncated: Option<bool>,
    #[serde(default)]
    pub(super) behavior_prob: Option<Scalar>,
    #[serde(default)]
    pub(super) behavior_log_prob: Option<Scalar>,
    #[serde(default)]
    pub(super) pscore: Option<Scalar>,
}

#[cfg(feature = "json")]
impl<A> Record<A> {
    /// The record's propensity fields, in the order [`RecordPropensities::push`] reads.
    pub(super) fn propensity(&self) -> (Option<Scalar>, Option<Scalar>, Option<Scalar>) {
        (self.behavior_prob, self.behavior_log_prob, self.pscore)
    }
}

#[cfg(feature = "json")]
impl<A: serde::de::DeserializeOwned> Record<A> {
    /// Line `line_no` of `source` as a record.
    pub(super) fn read(line: &str, source: &str, line_no: usize) -> Result<Self> {
        serde_json::from_str(line).map_err(|e| Error::Parse {
            path: source.to_string(),
            location: format!("line {line_no}, column {}", e.column()),
            reason: e.to_string(),
        })
    }
}

/// The end flags of a log's JSON-lines records as they are read: one form for every
/// record, and each record's `truncated` flag when the form has one.
#[cfg(feature = "json")]
#[derive(Default)]
pub(super) struct RecordEnds {
    pub(super) form: Option<EndFlags>,
    pub(super) truncated: Vec<bool>,
}

#[cfg(feature = "json")]
impl RecordEnds {
    /// Record `line_no`'s end flags: whether its next state is terminal.
    pub(super) fn read<A>(&mut self, r: &Record<A>, source: &str, line_no: usize) -> Result<bool> {
        let (terminated, cut, flags) = record_flags(r.done, r.terminated, r.truncated)
            .map_err(|e| parse_err(source, line_no, e))?;
        if *self.form.get_or_insert(flags) != flags {
            return Err(parse_err(
                source,
                line_no,
                "end flags change form: every record needs `done`, or every record \
                 `terminated` and `truncated`",
            ));
        }
        if flags == EndFlags::TerminatedTruncated {
            self.truncated.push(cut);
        }
        Ok(terminated)
    }
}

/// Field `field`'s values of a JSON-lines record checked: `width` of them (at least
/// one), each finite.
#[cfg(feature = "json")]
pub(super) fn finite_values(
    source: &str,
    line: usize,
    field: &str,
    v: &[Scalar],
    width: usize,
) -> Result<()> {
    if v.len() != width || width == 0 {
        let why = format!(
            "field {field}: {} values, expected {width} (and at least 1)",
            v.len()
        );
        return Err(parse_err(source, line, why));
    }
    if let Some(j) = v.iter().position(|x| !x.is_finite()) {
        let why = format!("field {field}[{j}]: expected a finite number, got {}", v[j]);
        return Err(parse_err(source, line, why));
    }
    Ok(())
}

/// A JSON-lines record's end flags from its `done`, `terminated` and `truncated` fields:
/// `(terminated, truncated)` and their form, or why they are malformed.
#[cfg(feature = "json")]
pub(super) fn record_flags(
    done: Option<bool>,
    terminated: Option<bool>,
    truncated: Option<bool>,
) -> std::result::Result<(bool, bool, EndFlags), &'static str> {
    match (done, terminated, truncated) {
        (Some(d), None, None) => Ok((d, false, EndFlags::Done)),
        (None, Some(te), Some(tr)) => Ok((te, tr, EndFlags::TerminatedTruncated)),
        (Some(_), _, _) => Err("give either `done` or `terminated` and `truncated`, not both"),
        (None, None, None) => Err("missing field `done` (or `terminated` and `truncated`)"),
        (None, _, _) => Err("`terminated` and `truncated` go together; one is missing"),
    }
}

#[cfg(feature = "json")]
fn parse_jsonl(text: &str, source: &str, n_actions: usize) -> Result<super::CsvRows> {
    let mut data: Option<Dataset> = None;
    let mut lines = Vec::new();
    let mut ends = RecordEnds::default();
    let mut behavior = super::behavior::RecordPropensities::default();
    for (ln, line) in text.lines().enumerate() {
        let line_no = ln + 1;
        if line.trim().is_empty() {
            continue;
        }
        let r: Record = Record::read(line, source, line_no)?;
        let d = data.as_ref().map_or(r.state.len(), Dataset::state_dim);
        finite_values(source, line_no, "state", &r.state, d)?;
        finite_values(source, line_no, "next_state", &r.next_state, d)?;
        if !r.reward.is_finite() {
            return Err(parse_err(
                source,
                line_no,
                "field reward: expected a finite number",
            ));
        }
        if r.action >= n_actions {
            return Err(parse_err(
                source,
                line_no,
                format!("field action: {} is out of range 0..{n_actions}", r.action),
            ));
        }
        let terminated = ends.read(&r, source, line_no)?;
        behavior
            .push(r.propensity())
            .map_err(|why| parse_err(source, line_no, why))?;
        let data = data.get_or_insert_with(|| Dataset::new(d));
        data.push(Transition {
            episode: r.episode,
            t: r.t,
            state: &r.state,
            action: r.action,
            reward: r.reward,
            next_state: &r.next_state,
            terminated,
        });
        lines.push(line_no);
    }
    Ok(super::CsvRows {
        data: data.unwrap_or_else(|| Dataset::new(0)),
        lines,
        flags: ends.form.unwrap_or_default(),
        truncated: ends.truncated,
        behavior: behavior.finish(),
    })
}

#[cfg(not(feature = "json"))]
fn parse_jsonl(_: &str, source: &str, _: usize) -> Result<super::CsvRows> {
    Err(parse_err(
        source,
        1,
        "JSON-lines logs need the `json` feature; use the transition CSV",
    ))
}
