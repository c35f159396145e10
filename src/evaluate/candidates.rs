//! Naming the candidate policies of one evaluation: `NAME=FILE` or `NAME=COMMAND`
//! arguments (the name optional), a list file of them, and the true values a user may
//! know for them (`--truth`).
//!
//! ```
//! use ssw::evaluate::candidates::{PolicySource, parse_policy_list};
//!
//! let list = "# candidates\npolicy greedy=nets/greedy.json\npolicy-command noisy=python3 p.py --eps 0.3\n";
//! let c = parse_policy_list(list, std::path::Path::new("runs"), "list.txt")?;
//! assert_eq!(c[0].name, "greedy");
//! assert_eq!(c[0].source, PolicySource::File("runs/nets/greedy.json".into()));
//! assert_eq!(c[1].source, PolicySource::Command("python3 p.py --eps 0.3".into()));
//! # Ok::<(), ssw::Error>(())
//! ```

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::{Error, Result, Scalar};

/// Where a candidate policy comes from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum PolicySource {
    /// A policy file (network, archive, actor or action table).
    File(PathBuf),
    /// A program serving the policy, as its command line.
    Command(String),
    /// A function of the front end's (a Python callable), by the label it is recorded by;
    /// the front end's loader makes it a policy.
    Callable(String),
}

/// A candidate policy with its name.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct NamedPolicy {
    /// The name it is reported by (and its output directory's).
    pub name: String,
    /// Where it comes from.
    pub source: PolicySource,
    /// Whether the name was given (rather than derived from the file or the order).
    pub named: bool,
}

/// Whether `name` can name a policy: letters, digits, `_`, `-` and `.`, not starting
/// with `.`, at most 64 characters (it names a directory).
pub fn valid_name(name: &str) -> bool {
    !name.is_empty()
        && name.len() <= 64
        && !name.starts_with('.')
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.'))
}

/// Splits `NAME=REST` when the part before the first `=` is a [valid name].
fn split_name(arg: &str) -> Option<(&str, &str)> {
    let (name, rest) = arg.split_once('=')?;
    (valid_name(name) && !rest.is_empty()).then_some((name, rest))
}

/// A `--policy` argument: `NAME=FILE` or `FILE` (an existing file whose own name holds
/// `=` is read as a file). Unnamed, it is named by the file's stem.
pub fn policy_file_arg(arg: &str) -> NamedPolicy {
    match split_name(arg).filter(|_| !Path::new(arg).exists()) {
        Some((name, path)) => NamedPolicy {
            name: name.to_string(),
            source: PolicySource::File(path.into()),
            named: true,
        },
        None => NamedPolicy {
            name: Path::new(arg).file_stem().map_or_else(
                || "policy".to_string(),
                |s| s.to_string_lossy().into_owned(),
            ),
            source: PolicySource::File(arg.into()),
            named: false,
        },
    }
}

/// A `--policy-command` argument: `NAME=COMMAND` or `COMMAND`; unnamed, the `index`-th
/// command (from 1) is named `commandINDEX`.
pub fn policy_command_arg(arg: &str, index: usize) -> NamedPolicy {
    match split_name(arg) {
        Some((name, command)) => NamedPolicy {
            name: name.to_string(),
            source: PolicySource::Command(command.to_string()),
            named: true,
        },
        None => NamedPolicy {
            name: format!("command{index}"),
            source: PolicySource::Command(arg.to_string()),
            named: false,
        },
    }
}

/// A list of candidates, one per line: `policy NAME=FILE` or `policy-command
/// NAME=COMMAND` (blank lines and lines starting with `#` skipped); relative files are
/// taken from `base` (the list's directory). `origin` names the list in errors.
///
/// # Errors
/// [`Error::InvalidInput`] naming the line for any other line, or a missing or invalid name.
pub fn parse_policy_list(text: &str, base: &Path, origin: &str) -> Result<Vec<NamedPolicy>> {
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let at = || format!("{origin} line {}", i + 1);
        let (kind, rest) = line.split_once(char::is_whitespace).unwrap_or((line, ""));
        let Some((name, value)) = split_name(rest.trim()) else {
            return Err(Error::input(
                at(),
                format!("expected NAME=..., with NAME of letters, digits, _ - . (got {rest:?})"),
            ));
        };
        let source = match kind {
            "policy" => PolicySource::File(base.join(value.trim())),
            "policy-command" => PolicySource::Command(value.trim().to_string()),
            other => {
                return Err(Error::input(
                    at(),
                    format!(
                        "unknown kind {other:?}: a line is `policy NAME=FILE` or \
                         `policy-command NAME=COMMAND`"
                    ),
                ));
            }
        };
        out.push(NamedPolicy {
            name: name.to_string(),
            source,
            named: true,
        });
    }
    Ok(out)
}

/// Checks that every candidate has a [valid name] and no two share one.
///
/// # Errors
/// [`Error::InvalidConfig`] naming the offending name (and, for a shared name, both
/// sources).
pub fn check_names(candidates: &[NamedPolicy]) -> Result<()> {
    let mut seen: BTreeMap<&str, &PolicySource> = BTreeMap::new();
    for c in candidates {
        if !valid_name(&c.name) {
            return Err(Error::config(
                "policy",
                format!(
                    "{:?} cannot name a policy: use letters, digits, _ - . (NAME=...)",
                    c.name
                ),
            ));
        }
        if let Some(first) = seen.insert(&c.name, &c.source) {
            return Err(Error::config(
                "policy",
                format!(
                    "two policies are named {:?} ({first:?} and {:?}): name them apart with NAME=...",
                    c.name, c.source
                ),
            ));
        }
    }
    Ok(())
}

/// The true values in a `--truth` file's JSON object (policy name to value), one per
/// candidate in their order.
///
/// # Errors
/// [`Error::InvalidInput`] naming the file if it is not such an object, a value is not a finite
/// number, or a candidate has no value.
pub fn truth_values(text: &str, origin: &str, candidates: &[NamedPolicy]) -> Result<Vec<Scalar>> {
    let values: BTreeMap<String, serde_json::Value> = serde_json::from_str(text).map_err(|e| {
        Error::input(
            origin,
            format!("expected a JSON object of policy name to true value: {e}"),
        )
    })?;
    candidates
        .iter()
        .map(|c| {
            let v = values.get(&c.name).ok_or_else(|| {
                Error::input(origin, format!("no true value for policy {:?}", c.name))
            })?;
            v.as_f64().filter(|v| v.is_finite()).ok_or_else(|| {
                Error::input(
                    origin,
                    format!("the true value of {:?} is not a finite number: {v}", c.name),
                )
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arguments_are_named_or_derived() {
        let p = policy_file_arg("best=runs/a.json");
        assert_eq!((p.name.as_str(), p.named), ("best", true));
        let p = policy_file_arg("runs/a.json");
        assert_eq!((p.name.as_str(), p.named), ("a", false));
        let c = policy_command_arg("python3 p.py --eps=0.3", 2);
        assert_eq!(c.name, "command2");
        assert_eq!(
            c.source,
            PolicySource::Command("python3 p.py --eps=0.3".into())
        );
        let c = policy_command_arg("noisy=python3 p.py", 1);
        assert_eq!(c.name, "noisy");
    }

    #[test]
    fn lists_and_names_are_checked() {
        let bad = parse_policy_list("policy a.json\n", Path::new("."), "l").unwrap_err();
        assert!(bad.to_string().contains("l line 1"), "{bad}");
        let bad = parse_policy_list("net a=x.json\n", Path::new("."), "l").unwrap_err();
        assert!(bad.to_string().contains("unknown kind"), "{bad}");
        let twice = [policy_file_arg("x/a.json"), policy_file_arg("y/a.json")];
        let e = check_names(&twice).unwrap_err();
        assert!(
            e.to_string().contains("two policies are named \"a\""),
            "{e}"
        );
        assert!(!valid_name("../up") && !valid_name(".hidden") && valid_name("e1-0.3"));
    }

    #[test]
    fn truth_needs_every_candidate() {
        let c = [policy_file_arg("a=x.json"), policy_file_arg("b=y.json")];
        assert_eq!(
            truth_values(r#"{"a": 1.5, "b": -2}"#, "t", &c).unwrap(),
            vec![1.5, -2.0]
        );
        let e = truth_values(r#"{"a": 1.5}"#, "t", &c).unwrap_err();
        assert!(
            e.to_string().contains("no true value for policy \"b\""),
            "{e}"
        );
        assert!(truth_values("[1, 2]", "t", &c).is_err());
    }
}
