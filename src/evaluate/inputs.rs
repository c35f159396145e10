//! Reading an evaluation's inputs from files, as every front end does: the spec, the log
//! and the queries of the spec's kind of action, checked, with their SHA-256 records;
//! and the candidates, loaded (a policy file) or started (a policy program).

use std::path::{Path, PathBuf};
use std::time::Duration;

use super::candidates::{NamedPolicy, PolicySource};
use super::{EvalPolicy, InputRecord, InputRole, load_box_queries, load_policy, load_queries};
use crate::data::log::Log;
use crate::env::{ActionSpace, Task, TaskSpec, UserTask};
use crate::policy::process::ProcessPolicy;
use crate::states::{QuerySet, States};
use crate::{Error, Result};

/// Where an evaluation's inputs are, and how the log is read.
#[derive(Clone, Debug, PartialEq)]
pub struct InputFiles {
    /// The logged transitions (CSV, JSON lines or `.npz`).
    pub data: PathBuf,
    /// The task spec (JSON).
    pub spec: PathBuf,
    /// The (state, action) queries (CSV), if any.
    pub queries: Option<PathBuf>,
    /// Clamp logged states outside the spec's bounds into them (warning) rather than
    /// refuse the log.
    pub clamp_states: bool,
    /// Clamp logged actions outside a box into it (warning) rather than refuse the log.
    pub clamp_actions: bool,
}

/// The log and the queries, of the spec's kind of action.
#[derive(Debug)]
pub enum KindOfLog {
    /// Discrete actions.
    Discrete(Log, QuerySet),
    /// A box of continuous actions.
    Box(Log<States>, QuerySet<States>),
}

impl KindOfLog {
    /// The log's transitions.
    pub fn transitions(&self) -> usize {
        match self {
            KindOfLog::Discrete(log, _) => log.data.len(),
            KindOfLog::Box(log, _) => log.data.len(),
        }
    }
}

/// Everything an evaluation reads besides the policies, checked.
#[derive(Debug)]
pub struct ReadInputs {
    /// The task of the spec.
    pub task: UserTask,
    /// The log and the queries.
    pub log: KindOfLog,
    /// The log check's warnings (clamped values), carried into every evaluation.
    pub warnings: Vec<String>,
    /// What reading the log noticed without it being a warning (a `done` at the horizon
    /// read as the time limit's cut).
    pub notes: Vec<String>,
}

impl InputFiles {
    /// Reads and checks the spec, the log and the queries.
    ///
    /// # Errors
    /// If a file cannot be read or fails its checks (the message names the file, the line
    /// and the field), or `clamp_actions` is asked for discrete actions.
    pub fn read(&self) -> Result<ReadInputs> {
        let spec = TaskSpec::load(&self.spec)?;
        let task = UserTask::new(spec, &self.spec.display().to_string())?;
        let (log, report) = match task.action_space() {
            ActionSpace::Discrete(n_actions) => {
                if self.clamp_actions {
                    return Err(Error::config(
                        "clamp-actions",
                        "the spec's actions are discrete (n_actions): there are no bounds to \
                         clamp logged actions into",
                    ));
                }
                let mut log = Log::load(&self.data, *n_actions)?;
                let report = log.check(&task, self.clamp_states)?;
                let queries = match &self.queries {
                    Some(path) => load_queries(path, &task)?,
                    None => QuerySet::new(task.state_dim()),
                };
                (KindOfLog::Discrete(log, queries), report)
            }
            ActionSpace::Box(bounds) => {
                let mut log = Log::load_continuous(&self.data, bounds.dim())?;
                let report = log.check_clamping(&task, self.clamp_states, self.clamp_actions)?;
                let queries = match &self.queries {
                    Some(path) => load_box_queries(path, &task)?,
                    None => QuerySet::new_box(task.state_dim(), bounds.dim()),
                };
                (KindOfLog::Box(log, queries), report)
            }
        };
        let mut notes = Vec::new();
        let cut = report.ends.done_at_horizon_read_as_truncated;
        if cut > 0 {
            notes.push(format!(
                "{cut} episode(s) end with done at the horizon on a task without a time \
                 feature: read as the time limit's cut (truncated), not a termination"
            ));
        }
        Ok(ReadInputs {
            task,
            log,
            warnings: report.warnings,
            notes,
        })
    }

    /// The log, the spec and the queries (when given) with their digests.
    ///
    /// # Errors
    /// If a file cannot be read.
    pub fn records(&self) -> Result<Vec<InputRecord>> {
        let mut records = vec![
            InputRecord::file(InputRole::Log, &self.data)?,
            InputRecord::file(InputRole::Spec, &self.spec)?,
        ];
        if let Some(q) = &self.queries {
            records.push(InputRecord::file(InputRole::Queries, q)?);
        }
        Ok(records)
    }
}

/// A candidate's source with its digest.
///
/// # Errors
/// If its file cannot be read.
pub fn policy_record(candidate: &NamedPolicy) -> Result<InputRecord> {
    match &candidate.source {
        PolicySource::File(path) => InputRecord::file(InputRole::Policy, path),
        PolicySource::Command(command) => Ok(InputRecord::command(command)),
        PolicySource::Callable(label) => Ok(InputRecord {
            role: InputRole::PolicyCallable,
            source: label.clone(),
            sha256: crate::sha256::hex(label.as_bytes()),
        }),
    }
}

/// How a candidate is named in messages.
pub fn describe(candidate: &NamedPolicy) -> String {
    match &candidate.source {
        PolicySource::File(path) if candidate.named => {
            format!("{} ({})", candidate.name, path.display())
        }
        PolicySource::File(path) => path.display().to_string(),
        PolicySource::Command(c) if candidate.named => format!("{} (`{c}`)", candidate.name),
        PolicySource::Command(c) => format!("`{c}`"),
        PolicySource::Callable(label) => format!("{} ({label})", candidate.name),
    }
}

/// A policy program's answer timeout from seconds.
///
/// # Errors
/// [`Error::InvalidConfig`] naming `policy-timeout` unless it is a positive finite number.
pub fn program_timeout(seconds: f64) -> Result<Duration> {
    if !(seconds.is_finite() && seconds > 0.0) {
        return Err(Error::config(
            "policy-timeout",
            "must be a positive number of seconds",
        ));
    }
    Ok(Duration::from_secs_f64(seconds))
}

/// A candidate policy loaded (a file) or started (a program answering within
/// `timeout_seconds`).
///
/// # Errors
/// If the file does not hold a policy that fits `task`, the timeout is not a positive
/// number (for a program), or the program cannot start.
pub fn load_candidate(
    task: &UserTask,
    candidate: &NamedPolicy,
    timeout_seconds: f64,
) -> Result<EvalPolicy> {
    match &candidate.source {
        PolicySource::File(path) => load_policy(path, task),
        PolicySource::Callable(label) => Err(Error::config(
            "policy",
            format!("{label} is a front end's function: its loader makes it a policy"),
        )),
        PolicySource::Command(command) => {
            let timeout = program_timeout(timeout_seconds)?;
            let program = match task.action_space() {
                ActionSpace::Discrete(n) => ProcessPolicy::start(command, *n, timeout)?,
                ActionSpace::Box(bounds) => {
                    ProcessPolicy::start_continuous(command, bounds.clone(), timeout)?
                }
            };
            Ok(EvalPolicy::Program(std::sync::Arc::new(program)))
        }
    }
}

/// `path` read as text.
///
/// # Errors
/// [`Error::Io`] naming the path.
pub fn read_text(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })
}
