//! A policy given as a table of its action at each logged state (CSV), for evaluating a
//! policy known only on the log.
//!
//! The table has the header `episode,t,action`: row `(e, t)` holds the policy's action at
//! state `t` of episode `e` of the log, that is, at the state of transition `t` and at the
//! next state of transition `t - 1`. An evaluation needs rows for every `t = 0` state (the
//! initial states) and for the next state of every transition that is not terminal (`t`
//! up to an episode's last `t + 1`).

use std::collections::HashMap;

use super::log::utf8_text;
use crate::{Error, Result};

fn parse_err(source: &str, location: impl Into<String>, reason: impl Into<String>) -> Error {
    Error::Parse {
        path: source.to_string(),
        location: location.into(),
        reason: reason.into(),
    }
}

/// A policy known by its action at each logged state (see the [module
/// documentation](self)).
#[derive(Clone, Debug, PartialEq)]
pub struct ActionTable {
    actions: HashMap<(usize, usize), usize>,
    source: String,
}

impl ActionTable {
    /// Parses a table; `source` names it in errors.
    pub fn parse(bytes: &[u8], source: &str, n_actions: usize) -> Result<Self> {
        let text = utf8_text(bytes, source)?;
        let mut lines = text.lines().enumerate();
        match lines.next() {
            Some((_, h)) if h.split(',').map(str::trim).eq(["episode", "t", "action"]) => {}
            Some((_, h)) if !h.trim().is_empty() => {
                return Err(parse_err(
                    source,
                    "line 1",
                    format!("header is {h:?}, expected \"episode,t,action\""),
                ));
            }
            _ => {
                return Err(parse_err(
                    source,
                    "line 1",
                    "empty file: expected the header episode,t,action",
                ));
            }
        }
        let mut actions = HashMap::new();
        for (ln, line) in lines {
            let at = format!("line {}", ln + 1);
            if line.trim().is_empty() {
                continue;
            }
            let f: Vec<&str> = line.split(',').map(str::trim).collect();
            if f.len() != 3 {
                return Err(parse_err(
                    source,
                    at,
                    format!("{} fields, expected 3 (episode,t,action)", f.len()),
                ));
            }
            let int = |j: usize, name: &str| {
                f[j].parse::<usize>().map_err(|_| {
                    parse_err(
                        source,
                        at.clone(),
                        format!(
                            "field {name}: expected a non-negative integer, got {:?}",
                            f[j]
                        ),
                    )
                })
            };
            let (e, t, a) = (int(0, "episode")?, int(1, "t")?, int(2, "action")?);
            if a >= n_actions {
                return Err(parse_err(
                    source,
                    at,
                    format!("field action: {a} is out of range 0..{n_actions}"),
                ));
            }
            if actions.insert((e, t), a).is_some() {
                return Err(parse_err(
                    source,
                    at,
                    format!("episode {e}, t = {t} appears twice"),
                ));
            }
        }
        if actions.is_empty() {
            return Err(parse_err(source, "line 2", "no rows after the header"));
        }
        Ok(ActionTable {
            actions,
            source: source.to_string(),
        })
    }

    /// The action at state `t` of episode `e` (original ids of the log).
    pub fn action_at(&self, episode: usize, t: usize) -> Option<usize> {
        self.actions.get(&(episode, t)).copied()
    }

    /// The action at state `t` of episode `e`, or an error naming the missing row and
    /// `why` it is needed.
    pub fn require(&self, episode: usize, t: usize, why: &str) -> Result<usize> {
        self.action_at(episode, t).ok_or_else(|| {
            parse_err(
                &self.source,
                format!("episode {episode}, t = {t}"),
                format!("no row: the policy's action there is needed ({why})"),
            )
        })
    }
}
