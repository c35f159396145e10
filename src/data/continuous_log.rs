//! Users' logs with continuous actions: the transition CSV with one column per action
//! dimension, `a0..a{k-1}`, in place of `action`,
//!
//! ```text
//! episode,t,s0,s1,s2,s3,a0,reward,next_s0,next_s1,next_s2,next_s3,terminated,truncated
//! 0,0,0.98,0.19,0.21,0,-1.25,-0.03,0.97,0.22,0.46,1,false,false
//! ```
//!
//! or JSON lines whose `action` is an array (`"action": [-1.25]`). Everything else (end
//! flags, episode checks, bounds) is as for discrete logs ([`super::log`]); the actions are
//! checked against the spec's box: a value outside it is an error naming the line and the
//! dimension, or with `--clamp-actions` is clamped into it with a warning.

use std::fmt::Write as _;

#[cfg(feature = "json")]
use super::log::finite_values;
use super::log::{EpisodeEnds, Log, LogActions, LogOrigin, parse_err, utf8_text};
use super::{ContinuousDataset, CsvLine, CsvRows, EndFlags, Transition};
use crate::Result;
#[cfg(feature = "json")]
use crate::Scalar;
use crate::env::{ActionSpace, ContinuousEnvironment, Task};
use crate::policy::ContinuousPolicy;
use crate::policy::continuous_rollout::{ContinuousRequest, run_continuous_episodes};
use crate::seed::Streams;
use crate::states::States;

impl LogActions for States {
    fn fits(&self, task: &dyn Task) -> std::result::Result<(), String> {
        match task.action_space() {
            ActionSpace::Box(b) if b.dim() == self.width() => Ok(()),
            ActionSpace::Box(b) => Err(format!(
                "the log's actions have {} values, the task spec's box has {} dimension(s)",
                self.width(),
                b.dim()
            )),
            ActionSpace::Discrete(n) => Err(format!(
                "the log's actions are vectors, but the task spec declares {n} discrete \
                 actions: write them as one integer column `action`"
            )),
        }
    }

    fn check_row(
        &mut self,
        row: usize,
        task: &dyn Task,
        clamp: bool,
    ) -> std::result::Result<Option<usize>, (Option<usize>, String)> {
        let Some(b) = task.action_space().as_box() else {
            return Err((None, "the task has no box of actions".into()));
        };
        let action = self.row_mut(row);
        let Some(j) = b.violation(action) else {
            return Ok(None);
        };
        if !clamp {
            return Err((
                Some(j),
                format!(
                    "{} lies outside the action bounds [{}, {}] (widen them in the spec, or \
                     pass --clamp-actions to clamp)",
                    action[j],
                    b.low()[j],
                    b.high()[j]
                ),
            ));
        }
        b.clamp(action);
        Ok(Some(j))
    }
}

/// The header's expected names for `k` action dimensions (or why it is wrong), with its
/// end flags and state width.
fn header(line: &str, k: usize) -> std::result::Result<(Vec<String>, EndFlags, usize), String> {
    let actions: Vec<String> = (0..k).map(|j| format!("a{j}")).collect();
    super::csv_header_with(line, &actions, &format!("a0..a{}", k - 1)).map_err(|why| {
        if why.starts_with("header has") {
            format!("{why} for {k} action dimension(s)")
        } else {
            why
        }
    })
}

/// The rows of a continuous-action transition CSV.
fn csv_rows(text: &str, source: &str, k: usize) -> Result<CsvRows<States>> {
    let mut lines = text.lines().enumerate();
    let head = super::csv_header_line(&mut lines, source)?;
    let (expected, flags, d) = header(head, k).map_err(|reason| parse_err(source, 1, reason))?;
    let mut rows = CsvRows::new(ContinuousDataset::new_continuous(d, k), flags, &expected);
    let (mut state, mut action, mut next) = (vec![0.0; d], vec![0.0; k], vec![0.0; d]);
    for (ln, line) in lines {
        let Some(row) = CsvLine::read(line, ln + 1, &expected, source)? else {
            continue;
        };
        for (j, s) in state.iter_mut().enumerate() {
            *s = row.num(2 + j)?;
        }
        for (j, a) in action.iter_mut().enumerate() {
            *a = row.num(2 + d + j)?;
        }
        for (j, s) in next.iter_mut().enumerate() {
            *s = row.num(3 + d + k + j)?;
        }
        let terminated = row.flag(3 + 2 * d + k)?;
        if flags == EndFlags::TerminatedTruncated {
            rows.truncated.push(row.flag(4 + 2 * d + k)?);
        }
        rows.push_propensity(&row)?;
        rows.data.push(Transition {
            episode: row.int(0)?,
            t: row.int(1)?,
            state: &state,
            action: &action,
            reward: row.num(2 + d + k)?,
            next_state: &next,
            terminated,
        });
        rows.lines.push(row.number);
    }
    Ok(rows)
}

#[cfg(feature = "json")]
fn jsonl_rows(text: &str, source: &str, k: usize) -> Result<CsvRows<States>> {
    let mut data: Option<ContinuousDataset> = None;
    let (mut lines, mut ends) = (Vec::new(), super::log::RecordEnds::default());
    let mut behavior = super::behavior::RecordPropensities::default();
    for (ln, line) in text.lines().enumerate() {
        let line_no = ln + 1;
        if line.trim().is_empty() {
            continue;
        }
        let r = super::log::Record::<Vec<Scalar>>::read(line, source, line_no)?;
        let d = data
            .as_ref()
            .map_or(r.state.len(), ContinuousDataset::state_dim);
        finite_values(source, line_no, "state", &r.state, d)?;
        finite_values(source, line_no, "next_state", &r.next_state, d)?;
        finite_values(source, line_no, "action", &r.action, k)?;
        if !r.reward.is_finite() {
            return Err(parse_err(
                source,
                line_no,
                "field reward: expected a finite number",
            ));
        }
        let terminated = ends.read(&r, source, line_no)?;
        behavior
            .push(r.propensity())
            .map_err(|why| parse_err(source, line_no, why))?;
        data.get_or_insert_with(|| ContinuousDataset::new_continuous(d, k))
            .push(Transition {
                episode: r.episode,
                t: r.t,
                state: &r.state,
                action: &r.action,
                reward: r.reward,
                next_state: &r.next_state,
                terminated,
            });
        lines.push(line_no);
    }
    Ok(CsvRows {
        data: data.unwrap_or_else(|| ContinuousDataset::new_continuous(0, k)),
        lines,
        flags: ends.form.unwrap_or_default(),
        truncated: ends.truncated,
        behavior: behavior.finish(),
    })
}

#[cfg(not(feature = "json"))]
fn jsonl_rows(_: &str, source: &str, _: usize) -> Result<CsvRows<States>> {
    Err(parse_err(
        source,
        1,
        "JSON-lines logs need the `json` feature; use the transition CSV",
    ))
}

impl Log<States> {
    /// Parses a log with `k`-dimensional continuous actions from bytes: JSON lines when
    /// the first non-blank byte is `{`, the transition CSV with `a0..a{k-1}` otherwise
    /// (see the [module documentation](self)).
    ///
    /// # Errors
    /// [`crate::Error::Parse`] naming the line and field of the first malformed value.
    pub fn parse_continuous(bytes: &[u8], source: &str, k: usize) -> Result<Self> {
        let text = utf8_text(bytes, source)?;
        let rows = match text.trim_start().as_bytes().first() {
            None => return Err(parse_err(source, 1, "empty file: expected transitions")),
            Some(b'{') => jsonl_rows(text, source, k)?,
            Some(_) => csv_rows(text, source, k)?,
        };
        if rows.data.is_empty() {
            let line = rows.lines.last().copied().unwrap_or(1);
            return Err(parse_err(source, line, "no transitions after the header"));
        }
        Ok(Log {
            data: rows.data,
            lines: rows.lines,
            source: source.to_string(),
            flags: rows.flags,
            truncated: rows.truncated,
            ends: EpisodeEnds::default(),
            origin: LogOrigin::Lines,
            read_warnings: Vec::new(),
            behavior: rows.behavior,
        })
    }
}

impl ContinuousDataset {
    /// The data set as the continuous-action transition CSV (see the [module
    /// documentation](self)), with a `done` column; numbers in Rust's shortest
    /// round-trip form, so the file reads back bit-exactly.
    pub fn to_csv(&self) -> String {
        let (d, k) = (self.state_dim(), self.action_dim());
        let mut out = String::with_capacity(self.len() * (24 * (2 * d + k + 3)));
        // Writing to a String cannot fail.
        out.push_str("episode,t");
        (0..d).for_each(|j| out.push_str(&format!(",s{j}")));
        (0..k).for_each(|j| out.push_str(&format!(",a{j}")));
        out.push_str(",reward");
        (0..d).for_each(|j| out.push_str(&format!(",next_s{j}")));
        out.push_str(",done\n");
        for i in 0..self.len() {
            let _ = write!(out, "{},{}", self.episode[i], self.t[i]);
            for v in self.state(i).iter().chain(self.actions.row(i)) {
                let _ = write!(out, ",{v}");
            }
            let _ = write!(out, ",{}", self.rewards[i]);
            for v in self.next_state(i) {
                let _ = write!(out, ",{v}");
            }
            let _ = writeln!(out, ",{}", self.terminated[i]);
        }
        out
    }
}

/// Records `episodes` episodes of a continuous-action `policy` on `env`, as
/// [`super::collect`] does for discrete ones: episode `i` draws from the stream
/// `(seed, "<label>/<i>")`; results do not depend on the thread count.
///
/// # Errors
/// As [`run_continuous_episodes`].
pub fn collect_continuous(
    env: &dyn ContinuousEnvironment,
    policy: &dyn ContinuousPolicy,
    episodes: usize,
    streams: Streams<'_>,
) -> Result<ContinuousDataset> {
    let outcomes = run_continuous_episodes(&ContinuousRequest {
        env,
        policy,
        episodes,
        gamma: 0.99,
        streams,
        record: true,
    })?;
    let mut data = ContinuousDataset::new_continuous(env.state_dim(), env.action_width());
    for (e, o) in outcomes.iter().enumerate() {
        for (t, s) in o.trajectory.iter().enumerate() {
            data.push(Transition {
                episode: e,
                t,
                state: &s.state,
                action: &s.action,
                reward: s.reward,
                next_state: &s.next_state,
                terminated: s.done,
            });
        }
    }
    Ok(data)
}
