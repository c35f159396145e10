//! Reading `(state, action)` queries from CSV: the header `s0,...,s{d-1},action` (or
//! `a0,...,a{k-1}` for a box of actions), one query per line, every state within the
//! task's declared bounds.

use super::log::utf8_text;
use crate::env::Task;
use crate::states::{QuerySet, States};
use crate::{Error, Result, Scalar};

fn parse_err(source: &str, location: impl Into<String>, reason: impl Into<String>) -> Error {
    Error::Parse {
        path: source.to_string(),
        location: location.into(),
        reason: reason.into(),
    }
}

/// Query tuples from CSV: header `s0,...,s{d-1},action`, one (state, action) per line,
/// within the task's bounds.
///
/// # Errors
/// A located parse error for a wrong header, field count, value or action.
pub fn parse_queries(bytes: &[u8], source: &str, task: &dyn Task) -> Result<QuerySet> {
    let n = task.n_actions();
    let mut out = QuerySet::new(task.state_dim());
    parse_rows(bytes, source, task, vec!["action".into()], |s, f, at| {
        let a = f[0]
            .parse::<usize>()
            .ok()
            .filter(|&a| a < n)
            .ok_or_else(|| {
                parse_err(
                    source,
                    at,
                    format!(
                        "field action: expected an integer in 0..{n}, got {:?}",
                        f[0]
                    ),
                )
            })?;
        out.push(s, a);
        Ok(())
    })?;
    Ok(out)
}

/// Query tuples for a task whose actions are a box: header `s0,...,s{d-1},a0,...,a{k-1}`,
/// one (state, action vector) per line, states within the task's bounds and actions
/// within its box.
///
/// # Errors
/// A located parse error for a wrong header, field count or value, or an action outside
/// the box; an error if the task's actions are not a box.
pub fn parse_box_queries(bytes: &[u8], source: &str, task: &dyn Task) -> Result<QuerySet<States>> {
    let bounds = task
        .action_space()
        .as_box()
        .ok_or_else(|| parse_err(source, "whole file", "the task's actions are not a box"))?;
    let k = bounds.dim();
    let mut out = QuerySet::new_box(task.state_dim(), k);
    let header = (0..k).map(|j| format!("a{j}")).collect();
    let mut action = vec![0.0; k];
    parse_rows(bytes, source, task, header, |s, f, at| {
        for (j, (v, field)) in action.iter_mut().zip(f).enumerate() {
            *v = field
                .parse::<Scalar>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| {
                    parse_err(
                        source,
                        at,
                        format!("field a{j}: expected a finite number, got {field:?}"),
                    )
                })?;
        }
        if let Some(j) = bounds.violation(&action) {
            return Err(parse_err(
                source,
                at,
                format!(
                    "field a{j}: {} lies outside the spec's action bounds [{}, {}]",
                    action[j],
                    bounds.low()[j],
                    bounds.high()[j]
                ),
            ));
        }
        out.push_box(s, &action);
        Ok(())
    })?;
    Ok(out)
}

/// Reads query lines: the header `s0,...,s{d-1}` then `action_header`; each line's
/// state (checked within the task's bounds) and action fields go to `push` with the
/// line's location.
fn parse_rows(
    bytes: &[u8],
    source: &str,
    task: &dyn Task,
    action_header: Vec<String>,
    mut push: impl FnMut(&[Scalar], &[&str], &str) -> Result<()>,
) -> Result<()> {
    let text = utf8_text(bytes, source)?;
    let d = task.state_dim();
    let mut header: Vec<String> = (0..d).map(|j| format!("s{j}")).collect();
    let width = d + action_header.len();
    header.extend(action_header);
    let mut lines = text.lines().enumerate();
    match lines.next() {
        Some((_, h))
            if h.split(',')
                .map(str::trim)
                .eq(header.iter().map(String::as_str)) => {}
        _ => {
            return Err(parse_err(
                source,
                "line 1",
                format!("expected the header {:?}", header.join(",")),
            ));
        }
    }
    let mut queries = 0;
    let mut s = Vec::with_capacity(d);
    for (ln, line) in lines {
        if line.trim().is_empty() {
            continue;
        }
        let at = format!("line {}", ln + 1);
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        if f.len() != width {
            return Err(parse_err(
                source,
                at,
                format!("{} fields, expected {width}", f.len()),
            ));
        }
        state_fields(&f[..d], task, &mut s).map_err(|reason| parse_err(source, &at, reason))?;
        push(&s, &f[d..], &at)?;
        queries += 1;
    }
    if queries == 0 {
        return Err(parse_err(source, "line 2", "no queries after the header"));
    }
    Ok(())
}

/// A query's state from its fields into `s`, each finite and within the task's bounds;
/// else why not.
fn state_fields(
    fields: &[&str],
    task: &dyn Task,
    s: &mut Vec<Scalar>,
) -> std::result::Result<(), String> {
    let (lo, hi) = (task.lower(), task.upper());
    s.clear();
    for (j, field) in fields.iter().enumerate() {
        match field.parse::<Scalar>() {
            Ok(v) if v.is_finite() && v >= lo[j] && v <= hi[j] => s.push(v),
            Ok(v) if v.is_finite() => {
                return Err(format!(
                    "field s{j}: {v} lies outside the declared bounds [{}, {}]",
                    lo[j], hi[j]
                ));
            }
            _ => {
                return Err(format!(
                    "field s{j}: expected a finite number, got {field:?}"
                ));
            }
        }
    }
    Ok(())
}

/// Reads a query file (see [`parse_queries`]).
pub fn load_queries(path: &std::path::Path, task: &dyn Task) -> Result<QuerySet> {
    let bytes = std::fs::read(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_queries(&bytes, &path.display().to_string(), task)
}

/// Reads a query file for a task whose actions are a box (see [`parse_box_queries`]).
///
/// # Errors
/// If the file cannot be read, or as [`parse_box_queries`].
pub fn load_box_queries(path: &std::path::Path, task: &dyn Task) -> Result<QuerySet<States>> {
    let bytes = std::fs::read(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_box_queries(&bytes, &path.display().to_string(), task)
}
