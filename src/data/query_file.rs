//! Reading `(state, action)` queries from CSV: the header `s0,...,s{d-1},action`, one
//! query per line, every state within the task's declared bounds.

use super::log::utf8_text;
use crate::env::Task;
use crate::states::QuerySet;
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
pub fn parse_queries(bytes: &[u8], source: &str, task: &dyn Task) -> Result<QuerySet> {
    let text = utf8_text(bytes, source)?;
    let d = task.state_dim();
    let mut header: Vec<String> = (0..d).map(|j| format!("s{j}")).collect();
    header.push("action".into());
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
    let (lo, hi) = (task.lower(), task.upper());
    let mut out = QuerySet::new(d);
    for (ln, line) in lines {
        if line.trim().is_empty() {
            continue;
        }
        let at = format!("line {}", ln + 1);
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        if f.len() != d + 1 {
            return Err(parse_err(
                source,
                at,
                format!("{} fields, expected {}", f.len(), d + 1),
            ));
        }
        let mut s = Vec::with_capacity(d);
        for j in 0..d {
            match f[j].parse::<Scalar>() {
                Ok(v) if v.is_finite() && v >= lo[j] && v <= hi[j] => s.push(v),
                Ok(v) if v.is_finite() => {
                    return Err(parse_err(
                        source,
                        at,
                        format!(
                            "field s{j}: {v} lies outside the declared bounds [{}, {}]",
                            lo[j], hi[j]
                        ),
                    ));
                }
                _ => {
                    return Err(parse_err(
                        source,
                        at,
                        format!("field s{j}: expected a finite number, got {:?}", f[j]),
                    ));
                }
            }
        }
        let a = f[d]
            .parse::<usize>()
            .ok()
            .filter(|&a| a < task.n_actions())
            .ok_or_else(|| {
                parse_err(
                    source,
                    at.clone(),
                    format!(
                        "field action: expected an integer in 0..{}, got {:?}",
                        task.n_actions(),
                        f[d]
                    ),
                )
            })?;
        out.push(&s, a);
    }
    if out.is_empty() {
        return Err(parse_err(source, "line 2", "no queries after the header"));
    }
    Ok(out)
}

/// Reads a query file (see [`parse_queries`]).
pub fn load_queries(path: &std::path::Path, task: &dyn Task) -> Result<QuerySet> {
    let bytes = std::fs::read(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_queries(&bytes, &path.display().to_string(), task)
}
