//! Evaluating several candidate policies on one log into an output directory, as every
//! front end does (the CLI's `ssw evaluate` with several policies; a binding calls the
//! same code): the model-based members fitted once and shared, each policy's evaluation
//! written as it finishes (`OUT/policies/NAME/evaluation.json`, with its printed summary
//! in `summary.txt`), a failing policy reported by name while the others go on, and the
//! selection table (`selection.json`, `selection.csv`, `selection.svg`) once every policy
//! has an evaluation. `OUT/run.json` records the settings and every input's SHA-256,
//! written once every input and policy has passed its checks (a refused run leaves
//! nothing that blocks the corrected one): the same run again resumes, evaluating only
//! what is missing.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::candidates::{NamedPolicy, truth_values};
use super::figure::selection_figure;
use super::inputs::{InputFiles, KindOfLog, describe, policy_record, read_text};
use super::selection::{Candidate, SelectionTable, selection_table};
use super::summary::summary;
use super::{
    EvalPolicy, EvaluateConfig, EvaluatedActions, Evaluation, InputRecord, InputRole, PolicyInputs,
    SharedFits, check_policy, evaluate_policy,
};
use crate::checked::Checked;
use crate::data::log::Log;
use crate::env::UserTask;
use crate::estimate::Method;
use crate::estimate::selection::PolicyResampling;
use crate::progress::Progress;
use crate::states::QuerySet;
use crate::{Error, Result, Scalar};

/// What every policy's evaluation in a run shares: the settings and the digests of the
/// log, the spec and the queries. A re-run resumes only when this is the same, and then
/// keeps each policy's evaluation whose own recorded inputs are still the policy's.
#[derive(Debug, PartialEq, Serialize, Deserialize)]
struct RunRecord {
    config: EvaluateConfig,
    inputs: Vec<InputRecord>,
}

/// Resampled policy sets behind the metrics' intervals with a truth file.
const POLICY_RESAMPLES: usize = 2000;

/// How the selection table picks and resamples.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SelectionSettings {
    /// The top-k of DOPE's precision and regret.
    pub top_k: usize,
    /// The method the picks are by (`None`: the first of the preference order with a
    /// value for every policy).
    pub pick_method: Option<Method>,
    /// The metrics' interval level.
    pub level: Scalar,
    /// The seed of the policy resamples.
    pub seed: u64,
}

/// A run of several candidates: where it writes, what it reads, how it loads each
/// candidate (a front end's loader: files and programs for the CLI).
pub struct Run<'a> {
    /// The output directory.
    pub out: &'a Path,
    /// Replace what `out` holds instead of resuming or refusing.
    pub force: bool,
    /// The settings, checked.
    pub config: &'a Checked<EvaluateConfig>,
    /// The log, the spec and the queries.
    pub files: &'a InputFiles,
    /// The candidates, in order, with distinct names.
    pub candidates: &'a [NamedPolicy],
    /// Loads (or starts) a candidate for the task.
    pub load: &'a dyn Fn(&UserTask, &NamedPolicy) -> Result<EvalPolicy>,
    /// The candidates' true values (a JSON object of name to value), if known.
    pub truth: Option<&'a Path>,
    /// How the table picks.
    pub selection: SelectionSettings,
}

impl std::fmt::Debug for Run<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Run")
            .field("out", &self.out)
            .field("candidates", &self.candidates.len())
            .finish()
    }
}

/// What a run's news is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum News {
    /// A phase of the run starts (the CLI shows it as the spinner's heading).
    Phase,
    /// A line to show: resuming, the log's warnings and notes.
    Line,
}

/// What a run tells its front end besides the stages' progress.
pub trait RunEvents: Progress {
    /// News to show.
    fn note(&self, kind: News, text: &str);
    /// A policy failed (the others go on).
    fn failed(&self, policy: &str, error: &Error);

    /// Whether the front end asks the run to stop (Ctrl-C): checked before each policy's
    /// evaluation, which then ends the run with [`Error::Interrupted`] (the evaluations
    /// written are kept; the same run resumes).
    fn stop_requested(&self) -> bool {
        false
    }
}

/// What a finished run holds.
#[derive(Debug)]
pub struct RunOutcome {
    /// The selection table (written as `selection.json`, `.csv` and `.svg`).
    pub table: SelectionTable,
    /// Every candidate's evaluation, in order.
    pub evaluations: Vec<Evaluation>,
    /// How many were kept from an earlier run.
    pub resumed: usize,
}

/// Where a policy's evaluation is written in a run's directory `out`.
pub fn evaluation_path(out: &Path, name: &str) -> PathBuf {
    out.join("policies").join(name).join("evaluation.json")
}

impl Run<'_> {
    /// Evaluates every candidate without an evaluation from an earlier run into `out`
    /// and writes the selection table.
    ///
    /// # Errors
    /// If an input or a candidate fails its checks (before anything is written), `out`
    /// holds another run (without `force`), a shared fit fails, or any policy failed
    /// (the others' evaluations are kept: the same run again evaluates only those).
    pub fn run(&self, events: &dyn RunEvents) -> Result<RunOutcome> {
        let truth = match self.truth {
            Some(path) => Some(truth_values(
                &read_text(path)?,
                &path.display().to_string(),
                self.candidates,
            )?),
            None => None,
        };
        if self.selection.top_k == 0 {
            return Err(Error::config("top-k", "must be at least 1"));
        }
        let record = RunRecord {
            config: (**self.config).clone(),
            inputs: self.files.records()?,
        };
        let resume = prepare_out(self.out, self.force, &record)?;
        // Each policy's inputs as its evaluation records them: the shared ones, then its own.
        let inputs: Vec<Vec<InputRecord>> = self
            .candidates
            .iter()
            .map(|c| {
                let mut own = record.inputs.clone();
                own.push(policy_record(c)?);
                Ok(own)
            })
            .collect::<Result<_>>()?;
        let mut done: Vec<Option<Evaluation>> = self
            .candidates
            .iter()
            .zip(&inputs)
            .map(|(c, own)| match resume {
                true => finished(self.out, c, own),
                false => Ok(None),
            })
            .collect::<Result<_>>()?;
        let resumed = done.iter().filter(|d| d.is_some()).count();
        if resumed > 0 {
            events.note(
                News::Line,
                &format!(
                    "resuming {}: {resumed} of {} policies already evaluated",
                    self.out.display(),
                    self.candidates.len()
                ),
            );
        }
        if resumed < self.candidates.len() {
            self.evaluate_missing((&inputs, &record), &mut done, events)?;
        }
        let evaluations: Vec<Evaluation> = done.into_iter().flatten().collect();
        let truth_record = match self.truth {
            Some(path) => Some(InputRecord::file(InputRole::Truth, path)?),
            None => None,
        };
        let table = self.write_selection(&evaluations, (truth.as_deref(), truth_record))?;
        Ok(RunOutcome {
            table,
            evaluations,
            resumed,
        })
    }

    /// Reads the inputs, fits what the policies share and evaluates each policy without
    /// an evaluation in `done`, writing each as it finishes.
    fn evaluate_missing(
        &self,
        (inputs, record): (&[Vec<InputRecord>], &RunRecord),
        done: &mut [Option<Evaluation>],
        events: &dyn RunEvents,
    ) -> Result<()> {
        events.stage("reading and checking the inputs", 1);
        let read = self.files.read()?;
        events.advance();
        for w in &read.warnings {
            events.note(News::Line, &format!("warning: {w}"));
        }
        for n in &read.notes {
            events.note(News::Line, &format!("note: {n}"));
        }
        events.note(
            News::Phase,
            &format!(
                "evaluating {} policies on {} ({} transitions)",
                self.candidates.len(),
                self.files.data.display(),
                read.log.transitions()
            ),
        );
        let (task, warnings) = (&read.task, read.warnings);
        let missing = Missing {
            run: self,
            inputs,
            record,
            events,
        };
        let failed = match read.log {
            KindOfLog::Discrete(log, queries) => {
                missing.evaluate(task, (log, &queries), warnings, done)?
            }
            KindOfLog::Box(log, queries) => {
                missing.evaluate(task, (log, &queries), warnings, done)?
            }
        };
        if failed.is_empty() {
            return Ok(());
        }
        Err(Error::input(
            self.out.display().to_string(),
            format!(
                "{} of {} policies failed ({}); the others' evaluations are kept in {}: fix \
                 them and run the same command again to evaluate only what is missing",
                failed.len(),
                self.candidates.len(),
                failed.join(", "),
                self.out.join("policies").display()
            ),
        ))
    }

    /// Writes `selection.json`, `selection.csv` and `selection.svg`.
    fn write_selection(
        &self,
        evaluations: &[Evaluation],
        (truth, truth_record): (Option<&[Scalar]>, Option<InputRecord>),
    ) -> Result<SelectionTable> {
        let rows: Vec<Candidate<'_>> = self
            .candidates
            .iter()
            .zip(evaluations)
            .map(|(c, e)| Candidate {
                name: &c.name,
                evaluation: e,
                inputs: &e.inputs,
            })
            .collect();
        let s = self.selection;
        let resampling = PolicyResampling {
            resamples: POLICY_RESAMPLES,
            level: s.level,
            seed: s.seed,
            label: "evaluate/selection/policies",
        };
        let mut table = selection_table(&rows, truth, (s.top_k, s.pick_method), resampling);
        table.truth_input = truth_record;
        table.config = Some((**self.config).clone());
        let out = self.out;
        crate::artifact::save_json(&out.join("selection.json"), &table)?;
        crate::artifact::write_atomic(&out.join("selection.csv"), table.to_csv().as_bytes())?;
        crate::artifact::write_atomic(
            &out.join("selection.svg"),
            selection_figure(&table).as_bytes(),
        )?;
        Ok(table)
    }
}

/// A policy's evaluation from an earlier run into `out`, if there is one of this policy
/// on these `inputs` (as it records them) that reads as this version's evaluation.
fn finished(
    out: &Path,
    candidate: &NamedPolicy,
    inputs: &[InputRecord],
) -> Result<Option<Evaluation>> {
    let path = evaluation_path(out, &candidate.name);
    if !path.exists() {
        return Ok(None);
    }
    // One that does not read as this version's evaluation (written by an earlier
    // version's schema, or cut short) is evaluated again, and replaced.
    match crate::artifact::load_json::<Evaluation>(&path) {
        Ok(e) => Ok((e.inputs == inputs).then_some(e)),
        Err(Error::Parse { .. }) => Ok(None),
        Err(e) => Err(e),
    }
}

/// Whether the run resumes into `out`: an existing directory resumes when its `run.json`
/// is `record`, is replaced with `force`, and is refused otherwise. Writes nothing: the
/// run claims the directory ([`claim_out`]) only once its inputs have passed their
/// checks, so a refused run leaves nothing that blocks the corrected one.
fn prepare_out(out: &Path, force: bool, record: &RunRecord) -> Result<bool> {
    let path = out.join("run.json");
    let resume = !force
        && out.exists()
        && path.exists()
        && crate::artifact::load_json::<RunRecord>(&path).is_ok_and(|r| r == *record);
    if out.exists() && !force && !resume {
        return Err(Error::input(
            out.display().to_string(),
            "the output directory exists and is not this run's (its run.json records other \
             settings or inputs, or none): pass --force to replace what it holds, or choose \
             another --out",
        ));
    }
    Ok(resume)
}

/// Records `record` as the run of `out` (`out/run.json`, creating the directory): once
/// every input and policy has been read and checked, before anything is fitted.
fn claim_out(out: &Path, record: &RunRecord) -> Result<()> {
    crate::artifact::save_json(&out.join("run.json"), record)
}

/// What evaluating the missing policies needs besides the log.
struct Missing<'a> {
    run: &'a Run<'a>,
    /// Per candidate, the inputs its evaluation records.
    inputs: &'a [Vec<InputRecord>],
    /// What `run.json` records once the inputs have passed their checks.
    record: &'a RunRecord,
    events: &'a dyn RunEvents,
}

impl Missing<'_> {
    /// Every missing policy loaded and checked, then the shared fits, then each policy's
    /// evaluation, written as it finishes; the names of those that failed.
    fn evaluate<C: EvaluatedActions>(
        &self,
        task: &UserTask,
        (log, queries): (Log<C>, &QuerySet<C>),
        warnings: Vec<String>,
        done: &mut [Option<Evaluation>],
    ) -> Result<Vec<String>> {
        let run = self.run;
        let todo: Vec<usize> = (0..done.len()).filter(|&i| done[i].is_none()).collect();
        let mut policies = Vec::with_capacity(todo.len());
        for &i in &todo {
            let c = &run.candidates[i];
            let named = |e: Error| Error::config("policy", format!("{}: {e}", describe(c)));
            let p = (run.load)(task, c).map_err(named)?;
            check_policy::<C>(run.config, &p).map_err(named)?;
            policies.push(p);
        }
        claim_out(run.out, self.record)?;
        let models = policies.iter().any(|p| C::acting(p).is_some());
        let shared = SharedFits::fit(task, log, (run.config, models), self.events)?;
        let mut failed = Vec::new();
        for (n, (&i, policy)) in todo.iter().zip(&policies).enumerate() {
            let c = &run.candidates[i];
            if self.events.stop_requested() {
                return Err(Error::Interrupted {
                    at: format!("policy {}/{}: {}", n + 1, todo.len(), describe(c)),
                });
            }
            let phase = format!("policy {}/{}: {}", n + 1, todo.len(), describe(c));
            self.events.note(News::Phase, &phase);
            let inputs = PolicyInputs {
                policy,
                queries,
                warnings: warnings.clone(),
            };
            match evaluate_policy(task, &shared, inputs, run.config, self.events) {
                Ok(mut e) => {
                    e.inputs = self.inputs[i].clone();
                    let path = evaluation_path(run.out, &c.name);
                    crate::artifact::save_json(&path, &e)?;
                    let text = path.with_file_name("summary.txt");
                    crate::artifact::write_atomic(&text, summary(&e).as_bytes())?;
                    done[i] = Some(e);
                }
                Err(e) if self.events.stop_requested() => {
                    let at = format!("policy {}/{}: {}: {e}", n + 1, todo.len(), describe(c));
                    return Err(Error::Interrupted { at });
                }
                Err(e) => {
                    self.events.failed(&describe(c), &e);
                    failed.push(c.name.clone());
                }
            }
        }
        Ok(failed)
    }
}
