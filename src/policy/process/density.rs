//! The protocol's probability request: what importance sampling asks a policy program.
//! With the states (and, for a box, seeds) of a block of logged steps, ssw sends their
//! logged actions and `"request": "log_probs"`:
//!
//! ```text
//! {"batch": 18, "states": [[-0.52, 0.001, 3], [-0.48, 0.0, 3]], "request": "log_probs", "actions": [2, 0]}
//! {"batch": 18, "states": [[1.0, 0.0, 0.3, 5]], "seeds": [0], "request": "log_probs", "actions": [[0.52]]}
//! ```
//!
//! and the program answers `ln pi(a | s)` of each (the log-probability of a discrete
//! action, the log-density of a box's action vector; `null` where the policy never takes
//! it), or declines with its reason:
//!
//! ```text
//! {"log_probs": [-0.105, null]}
//! {"unavailable": "the controller is deterministic"}
//! ```
//!
//! A program written before the request ignores its fields and answers as for any batch:
//! for discrete actions its probabilities are read (its actions as a deterministic
//! policy's), and for a box its actions tell that it gives no densities, so the
//! importance-sampling family is skipped with that reason while FQE and MB run as before.

use faer::MatRef;

use super::{ProcessPolicy, clip, push_numbers, seeds_field};
use crate::env::ActionSpace;
use crate::policy::ActionDensity;
use crate::{Result, Scalar};

/// The logged actions a probability request asks about.
#[derive(Clone, Copy, Debug)]
pub(super) enum Requested<'a> {
    /// One index per state.
    Indices(&'a [usize]),
    /// One action vector per state, row-major.
    Vectors(&'a [Scalar]),
}

/// How far above 0 a discrete log-probability may be (rounding of a probability of 1).
const LOG_PROB_SLACK: Scalar = 1e-6;

impl ProcessPolicy {
    /// The program's `ln pi(a | s)` of each requested action at its row of `states`.
    ///
    /// # Errors
    /// If the program fails, or answers the wrong count, a value that is not a number or
    /// `null`, a discrete log-probability above 0, or none of the answers above.
    pub(super) fn density(
        &self,
        states: MatRef<'_, Scalar>,
        actions: Requested<'_>,
    ) -> Result<ActionDensity> {
        let rows = states.nrows();
        if rows == 0 {
            return Ok(ActionDensity::Values(Vec::new()));
        }
        let mut fields = match &self.actions {
            ActionSpace::Box(_) => seeds_field(&vec![0; rows]),
            ActionSpace::Discrete(_) => String::new(),
        };
        fields.push_str(", \"request\": \"log_probs\", \"actions\": [");
        match actions {
            Requested::Indices(a) => {
                let a: Vec<String> = a.iter().map(usize::to_string).collect();
                fields.push_str(&a.join(", "));
            }
            Requested::Vectors(v) => {
                let k = v.len() / rows;
                for (i, row) in v.chunks(k.max(1)).enumerate() {
                    fields.push_str(if i == 0 { "[" } else { ", [" });
                    push_numbers(&mut fields, row.iter().copied());
                    fields.push(']');
                }
            }
        }
        fields.push(']');
        self.exchange(states, &fields, |reply, batch| {
            self.read_density(reply, batch, actions, rows)
        })
    }

    /// The answer to a probability request for `rows` states.
    fn read_density(
        &self,
        reply: &str,
        batch: u64,
        actions: Requested<'_>,
        rows: usize,
    ) -> Result<ActionDensity> {
        let value: serde_json::Value = serde_json::from_str(reply).map_err(|e| {
            self.error(
                batch,
                format!("its answer is not one JSON line ({e}): {}", clip(reply)),
            )
        })?;
        if let Some(logs) = value.get("log_probs") {
            return self.log_probs(logs, batch, rows).map(ActionDensity::Values);
        }
        if let Some(why) = value.get("unavailable") {
            let why = why.as_str().map_or_else(|| why.to_string(), str::to_string);
            return Ok(ActionDensity::Unavailable(format!(
                "the policy program gives no probabilities: {why}"
            )));
        }
        match (actions, self.parse(reply, batch, rows)?) {
            (Requested::Indices(a), super::Answer::Probabilities(p)) => {
                let n = p.len() / rows;
                let logs = a.iter().enumerate().map(|(i, &a)| p[i * n + a].ln());
                Ok(ActionDensity::Values(logs.collect()))
            }
            (Requested::Indices(a), super::Answer::Actions(took)) => {
                let logs = a.iter().zip(&took).map(
                    |(a, t)| {
                        if a == t { 0.0 } else { Scalar::NEG_INFINITY }
                    },
                );
                Ok(ActionDensity::Values(logs.collect()))
            }
            _ => Ok(ActionDensity::Unavailable(
                "the policy program answered the probability request with actions, not \
                 \"log_probs\": it gives no densities (docs/inputs.md, the probability \
                 request)"
                    .into(),
            )),
        }
    }

    /// A `log_probs` array of `rows` numbers (or `null` for probability 0), checked.
    fn log_probs(&self, logs: &serde_json::Value, batch: u64, rows: usize) -> Result<Vec<Scalar>> {
        let logs = logs.as_array().filter(|l| l.len() == rows).ok_or_else(|| {
            self.error(batch, format!("\"log_probs\" does not hold {rows} values"))
        })?;
        let discrete = self.actions.n_discrete().is_some();
        logs.iter()
            .enumerate()
            .map(|(i, v)| match v.as_f64() {
                _ if v.is_null() => Ok(Scalar::NEG_INFINITY),
                Some(l) if l.is_finite() && !(discrete && l > LOG_PROB_SLACK) => {
                    Ok(if discrete { l.min(0.0) } else { l })
                }
                _ => Err(self.error(
                    batch,
                    format!(
                        "log-probability {v} for state {i} is not {} (or null for \
                         probability 0)",
                        if discrete {
                            "a finite number <= 0"
                        } else {
                            "a finite number"
                        }
                    ),
                )),
            })
            .collect()
    }
}
