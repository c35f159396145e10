//! The behavior policy's propensities a log may carry: the probability (for discrete
//! actions) or the density (for a box) with which the logging policy chose each logged
//! action, what the importance-sampling estimators divide by (docs/method.md §20).
//!
//! A log carries them in one extra column (CSV: the header's last field, after the end
//! flags; JSON lines: a field of every record; `.npz`: an array of one value per
//! transition), under one of three names:
//!
//! - `behavior_prob`: the probability of the logged action, in `(0, 1]` (discrete
//!   actions only: a density is not a probability);
//! - `behavior_log_prob`: its natural logarithm (for a box, the log-density), finite;
//! - `pscore`: SCOPE-RL's name: the probability (discrete actions) or the density (a
//!   box), finite and positive.
//!
//! Values are checked when the log is [checked](super::log::Log::check) against its task,
//! naming the row and the column of the first bad one.

use crate::Scalar;

/// Which column a log's propensities came in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PropensityColumn {
    /// `behavior_prob`: the probability of the logged action.
    Prob,
    /// `behavior_log_prob`: its logarithm (a log-density for a box).
    LogProb,
    /// `pscore`: the probability or, for a box, the density (SCOPE-RL's name).
    Pscore,
}

impl PropensityColumn {
    /// Every column name a log may use.
    pub const ALL: [PropensityColumn; 3] = [
        PropensityColumn::Prob,
        PropensityColumn::LogProb,
        PropensityColumn::Pscore,
    ];

    /// The column's (and array's, and JSON field's) name.
    pub fn name(self) -> &'static str {
        match self {
            PropensityColumn::Prob => "behavior_prob",
            PropensityColumn::LogProb => "behavior_log_prob",
            PropensityColumn::Pscore => "pscore",
        }
    }

    /// The column named `name`, if it is one.
    pub fn of_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|c| c.name() == name)
    }

    /// Why `value` is not a valid propensity in this column (`discrete`: the task's
    /// actions are indices), or `None` if it is.
    fn invalid(self, value: Scalar, discrete: bool) -> Option<String> {
        if !value.is_finite() {
            return Some(format!("expected a finite number, got {value}"));
        }
        match (self, discrete) {
            (PropensityColumn::Prob, false) => Some(
                "behavior_prob is a probability, which a box of actions does not have: give \
                 the log-density as behavior_log_prob (or the density as pscore)"
                    .into(),
            ),
            (PropensityColumn::Prob | PropensityColumn::Pscore, true)
                if !(value > 0.0 && value <= 1.0) =>
            {
                Some(format!(
                    "{value} is not a probability in (0, 1] (an action the behavior never \
                     takes cannot have been logged)"
                ))
            }
            (PropensityColumn::Pscore, false) if value <= 0.0 => Some(format!(
                "{value} is not a positive density (the logged action must be one the \
                 behavior can take)"
            )),
            (PropensityColumn::LogProb, true) if value > 1e-12 => {
                Some(format!("{value} is the logarithm of a probability above 1"))
            }
            _ => None,
        }
    }
}

/// The behavior policy's propensity of each logged action, as the log gave it.
#[derive(Clone, Debug, PartialEq)]
pub struct Propensities {
    /// The column they came in.
    pub column: PropensityColumn,
    /// One value per transition, in the log's row order, as written.
    pub values: Vec<Scalar>,
}

impl Propensities {
    /// Each row's log-probability (for a box, log-density) of its logged action.
    pub fn log_values(&self) -> Vec<Scalar> {
        match self.column {
            PropensityColumn::LogProb => self.values.clone(),
            PropensityColumn::Prob | PropensityColumn::Pscore => {
                self.values.iter().map(|p| p.ln()).collect()
            }
        }
    }

    /// The first row whose value is not a valid propensity for a task with `discrete`
    /// actions, with why.
    pub fn first_invalid(&self, discrete: bool) -> Option<(usize, String)> {
        self.values
            .iter()
            .enumerate()
            .find_map(|(i, &v)| self.column.invalid(v, discrete).map(|why| (i, why)))
    }

    /// The values of rows `rows` (a log's rows after some were dropped), in that order.
    pub fn select(&self, rows: &[usize]) -> Self {
        Propensities {
            column: self.column,
            values: rows.iter().map(|&i| self.values[i]).collect(),
        }
    }
}

/// A header's fields with a trailing propensity column split off: the fields before it
/// and the column, if the last field names one.
pub(crate) fn split_header<'h>(fields: &[&'h str]) -> (Vec<&'h str>, Option<PropensityColumn>) {
    match fields.split_last() {
        Some((last, rest)) => match PropensityColumn::of_name(last) {
            Some(c) => (rest.to_vec(), Some(c)),
            None => (fields.to_vec(), None),
        },
        None => (Vec::new(), None),
    }
}

/// The propensities of JSON-lines records as they are read: one column for every record
/// (or none for every record).
#[cfg(feature = "json")]
#[derive(Debug, Default)]
pub(crate) struct RecordPropensities {
    column: Option<Option<PropensityColumn>>,
    values: Vec<Scalar>,
}

#[cfg(feature = "json")]
impl RecordPropensities {
    /// Reads one record's fields (`prob`, `log_prob`, `pscore`: which it has); `Err` with
    /// why when it has several, or a different one from the first record.
    pub(crate) fn push(
        &mut self,
        (prob, log_prob, pscore): (Option<Scalar>, Option<Scalar>, Option<Scalar>),
    ) -> std::result::Result<(), String> {
        let given: Vec<(PropensityColumn, Scalar)> = [
            (PropensityColumn::Prob, prob),
            (PropensityColumn::LogProb, log_prob),
            (PropensityColumn::Pscore, pscore),
        ]
        .into_iter()
        .filter_map(|(c, v)| v.map(|v| (c, v)))
        .collect();
        if given.len() > 1 {
            return Err(
                "give one of behavior_prob, behavior_log_prob and pscore, not several".into(),
            );
        }
        let this = given.first().map(|(c, _)| *c);
        let first = *self.column.get_or_insert(this);
        if first != this {
            let name = |c: Option<PropensityColumn>| c.map_or("no propensity", |c| c.name());
            return Err(format!(
                "this record has {}, the first record {}: every record needs the same \
                 propensity field, or none",
                name(this),
                name(first)
            ));
        }
        if let Some((_, v)) = given.first() {
            self.values.push(*v);
        }
        Ok(())
    }

    /// The propensities read, if the records had them.
    pub(crate) fn finish(self) -> Option<Propensities> {
        self.column.flatten().map(|column| Propensities {
            column,
            values: self.values,
        })
    }
}

/// The propensities of a log's arrays (the one of `names` present among `arrays`'
/// names), checked to be one per transition by the caller.
///
/// # Errors
/// Why, if more than one of the three names is present.
pub fn array_column<'a>(
    names: impl Iterator<Item = &'a str>,
) -> std::result::Result<Option<PropensityColumn>, &'static str> {
    let found: Vec<PropensityColumn> = names.filter_map(PropensityColumn::of_name).collect();
    match found.as_slice() {
        [] => Ok(None),
        [c] => Ok(Some(*c)),
        _ => Err("give one of the arrays behavior_prob, behavior_log_prob and pscore, not several"),
    }
}
