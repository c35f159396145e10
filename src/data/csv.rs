//! The transition CSV's reading: the header's expected fields (the end flags' two forms,
//! an optional trailing propensity column), one data line split into checked fields, and
//! the rows read so far. Shared by the discrete and the continuous-action logs.

use super::Dataset;
use super::behavior::{Propensities, PropensityColumn};
use super::log;
use crate::{Error, Result, Scalar};

/// How a log marks the end of its episodes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum EndFlags {
    /// One `done` column: the next state is terminal (see [`log`] for how `done` at the
    /// spec's horizon is read).
    #[default]
    Done,
    /// Gymnasium's (>= 0.26) and Minari's `terminated` and `truncated` columns.
    TerminatedTruncated,
}

impl EndFlags {
    /// How many columns the flags take.
    pub fn columns(self) -> usize {
        match self {
            EndFlags::Done => 1,
            EndFlags::TerminatedTruncated => 2,
        }
    }
}

/// The field names a transition CSV header must have, given its field count and last
/// field, with the end flags they declare (or why the header is wrong).
pub(super) fn csv_header(header: &str) -> std::result::Result<(Vec<String>, EndFlags), String> {
    csv_header_with(header, &["action".to_string()], "action")
        .map(|(expected, flags, _)| (expected, flags))
}

/// [`csv_header`] for the action columns `actions` (`action`, or `a0..a{k-1}` for
/// continuous actions, named `shown` in messages), also returning the state width.
pub(crate) fn csv_header_with(
    header: &str,
    actions: &[String],
    shown: &str,
) -> std::result::Result<(Vec<String>, EndFlags, usize), String> {
    let all: Vec<&str> = header.split(',').map(str::trim).collect();
    let (cols, propensity) = super::behavior::split_header(&all);
    let flags = if cols.last() == Some(&"truncated") {
        EndFlags::TerminatedTruncated
    } else {
        EndFlags::Done
    };
    let flag_names: &[&str] = match flags {
        EndFlags::Done => &["done"],
        EndFlags::TerminatedTruncated => &["terminated", "truncated"],
    };
    let fixed = 3 + actions.len() + flag_names.len();
    if cols.len() < fixed + 2 || !(cols.len() - fixed).is_multiple_of(2) {
        return Err(format!(
            "header has {} fields; expected episode,t,s0..,{shown},reward,next_s0..,done \
             (or ..,terminated,truncated), optionally followed by behavior_prob, \
             behavior_log_prob or pscore",
            all.len()
        ));
    }
    let d = (cols.len() - fixed) / 2;
    let mut expected = vec!["episode".to_string(), "t".to_string()];
    expected.extend((0..d).map(|j| format!("s{j}")));
    expected.extend(actions.iter().cloned());
    expected.push("reward".into());
    expected.extend((0..d).map(|j| format!("next_s{j}")));
    expected.extend(flag_names.iter().map(|f| f.to_string()));
    expected.extend(propensity.map(|c| c.name().to_string()));
    if let Some((j, (got, want))) = cols
        .iter()
        .chain(propensity.map(|c| c.name()).iter())
        .zip(&expected)
        .enumerate()
        .find(|(_, (g, w))| *g != w)
    {
        return Err(format!(
            "header field {} is {got:?}, expected {want:?}",
            j + 1
        ));
    }
    Ok((expected, flags, d))
}

/// One data line of a transition CSV, split into its fields.
pub(crate) struct CsvLine<'a> {
    pub(crate) fields: Vec<&'a str>,
    pub(crate) expected: &'a [String],
    pub(crate) number: usize,
    pub(crate) source: &'a str,
}

/// The first line of a transition CSV (its header), from `lines`.
pub(crate) fn csv_header_line<'t>(
    lines: &mut impl Iterator<Item = (usize, &'t str)>,
    source: &str,
) -> Result<&'t str> {
    match lines.next() {
        Some((_, h)) if !h.trim().is_empty() => Ok(h),
        _ => Err(log::parse_err(
            source,
            1,
            "empty file: expected a header line",
        )),
    }
}

impl<'a> CsvLine<'a> {
    /// Line `number` of `source` split into its fields, which must be as many as the
    /// header's `expected`; `None` for a blank line.
    pub(crate) fn read(
        line: &'a str,
        number: usize,
        expected: &'a [String],
        source: &'a str,
    ) -> Result<Option<Self>> {
        if line.trim().is_empty() {
            return Ok(None);
        }
        let row = CsvLine {
            fields: line.split(',').map(str::trim).collect(),
            expected,
            number,
            source,
        };
        if row.fields.len() != expected.len() {
            let why = format!("{} fields, expected {}", row.fields.len(), expected.len());
            return Err(log::parse_err(source, number, why));
        }
        Ok(Some(row))
    }
}

impl CsvLine<'_> {
    pub(crate) fn err(&self, j: usize, what: &str) -> Error {
        Error::Parse {
            path: self.source.to_string(),
            location: format!("line {}", self.number),
            reason: format!(
                "field {} ({}): {what}, got {:?}",
                j + 1,
                self.expected[j],
                self.fields[j]
            ),
        }
    }

    pub(crate) fn int(&self, j: usize) -> Result<usize> {
        self.fields[j]
            .parse::<usize>()
            .map_err(|_| self.err(j, "expected a non-negative integer"))
    }

    pub(crate) fn num(&self, j: usize) -> Result<Scalar> {
        match self.fields[j].parse::<Scalar>() {
            Ok(v) if v.is_finite() => Ok(v),
            Ok(_) => Err(self.err(j, "expected a finite number")),
            Err(_) => Err(self.err(j, "expected a number")),
        }
    }

    /// The line's `(episode, t, action, reward)`, its states written into `state` and
    /// `next` (each of the header's width).
    pub(super) fn transition(
        &self,
        n_actions: Option<usize>,
        state: &mut [Scalar],
        next: &mut [Scalar],
    ) -> Result<(usize, usize, usize, Scalar)> {
        let d = state.len();
        let episode = self.int(0)?;
        let t = self.int(1)?;
        for (k, s) in state.iter_mut().enumerate() {
            *s = self.num(2 + k)?;
        }
        let action = self.int(2 + d)?;
        if let Some(n) = n_actions
            && action >= n
        {
            return Err(self.err(2 + d, &format!("action out of range 0..{n}")));
        }
        let reward = self.num(3 + d)?;
        for (k, s) in next.iter_mut().enumerate() {
            *s = self.num(4 + d + k)?;
        }
        Ok((episode, t, action, reward))
    }

    /// Field `j` as a flag: `true` or `false` (also `1`/`0` and Python's `True`/`False`,
    /// as pandas and NumPy write them).
    pub(crate) fn flag(&self, j: usize) -> Result<bool> {
        match self.fields[j] {
            "true" | "True" | "1" => Ok(true),
            "false" | "False" | "0" => Ok(false),
            _ => Err(self.err(j, "expected true or false")),
        }
    }
}

/// The rows of a transition CSV: the data, each row's line, and the end flags' form
/// (with each row's `truncated` flag when the log has that column).
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct CsvRows<A = Vec<usize>> {
    pub(crate) data: Dataset<A>,
    pub(crate) lines: Vec<usize>,
    pub(crate) flags: EndFlags,
    pub(crate) truncated: Vec<bool>,
    /// The behavior's propensities, when the log has a column of them.
    pub(crate) behavior: Option<Propensities>,
}

impl<A> CsvRows<A> {
    /// Empty rows of `data`'s kind with `flags`, reading propensities from the header
    /// `expected` if its last field names them.
    pub(crate) fn new(data: Dataset<A>, flags: EndFlags, expected: &[String]) -> Self {
        let behavior = expected
            .last()
            .and_then(|f| PropensityColumn::of_name(f))
            .map(|column| Propensities {
                column,
                values: Vec::new(),
            });
        CsvRows {
            data,
            lines: Vec::new(),
            flags,
            truncated: Vec::new(),
            behavior,
        }
    }

    /// Reads `row`'s propensity (its last field) when the log has them.
    pub(crate) fn push_propensity(&mut self, row: &CsvLine<'_>) -> Result<()> {
        if let Some(b) = &mut self.behavior {
            b.values.push(row.num(row.fields.len() - 1)?);
        }
        Ok(())
    }
}
