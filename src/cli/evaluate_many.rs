//! `ssw evaluate` with several candidate policies: the model-based members fitted once
//! and shared, each policy's evaluation written as it finishes
//! (`OUT/policies/NAME/evaluation.json`, with its printed summary in `summary.txt`), a
//! failing policy reported by name while the others go on, and the selection table
//! (`selection.json`, `selection.csv`, `selection.svg`) once every policy has an
//! evaluation. `OUT/run.json` records the settings and every input's SHA-256, written
//! once every input and policy has passed its checks (a refused run leaves nothing that
//! blocks the corrected one): the same command again resumes, evaluating only what is
//! missing.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use serde::{Deserialize, Serialize};
use ssw::Error;
use ssw::data::log::Log;
use ssw::env::UserTask;
use ssw::estimate::selection::PolicyResampling;
use ssw::evaluate::candidates::{NamedPolicy, truth_values};
use ssw::evaluate::figure::selection_figure;
use ssw::evaluate::selection::{Candidate, selection_table};
use ssw::evaluate::summary::summary;
use ssw::evaluate::{
    EvaluateConfig, EvaluatedActions, Evaluation, InputRecord, InputRole, PolicyInputs, SharedFits,
    check_policy, evaluate_policy,
};
use ssw::progress::Progress as _;
use ssw::states::QuerySet;

use super::evaluate_args::{
    EvaluateArgs, KindOfLog, ReadInputs, common_records, config_of, describe, load_candidate,
    policy_record, read_inputs,
};
use super::progress::{Bars, Progress};

/// What every policy's evaluation in a run shares: the settings and the digests of the
/// log, the spec and the queries. A re-run resumes only when this is the same, and then
/// keeps each policy's evaluation whose own recorded inputs are still the policy's.
#[derive(Debug, PartialEq, Serialize, Deserialize)]
struct RunRecord {
    config: EvaluateConfig,
    inputs: Vec<InputRecord>,
}

/// Resampled policy sets behind the metrics' intervals with `--truth`.
const POLICY_RESAMPLES: usize = 2000;

/// Evaluates every candidate on the log and writes the selection table.
pub(super) fn run(args: &EvaluateArgs, candidates: &[NamedPolicy]) -> Result<ExitCode, Error> {
    let truth = match &args.truth {
        Some(path) => Some(truth_values(
            &read_text(path)?,
            &path.display().to_string(),
            candidates,
        )?),
        None => None,
    };
    if args.top_k == 0 {
        return Err(Error::config("top-k", "must be at least 1"));
    }
    super::install_threads(args.threads)?;
    let config = config_of(args).check()?;
    let record = RunRecord {
        config: (*config).clone(),
        inputs: common_records(args)?,
    };
    let resume = prepare_out(&args.out, args.force, &record)?;
    // Each policy's inputs as its evaluation records them: the shared ones, then its own.
    let inputs: Vec<Vec<InputRecord>> = candidates
        .iter()
        .map(|c| {
            let mut own = record.inputs.clone();
            own.push(policy_record(c)?);
            Ok(own)
        })
        .collect::<Result<_, Error>>()?;
    let mut done: Vec<Option<Evaluation>> = candidates
        .iter()
        .zip(&inputs)
        .map(|(c, own)| match resume {
            true => finished(&args.out, c, own),
            false => Ok(None),
        })
        .collect::<Result<_, Error>>()?;
    let skipped = done.iter().filter(|d| d.is_some()).count();
    if skipped > 0 {
        eprintln!(
            "resuming {}: {skipped} of {} policies already evaluated",
            args.out.display(),
            candidates.len()
        );
    }
    let failed = if skipped < candidates.len() {
        evaluate_missing(args, (candidates, &inputs), (&config, &record), &mut done)?
    } else {
        Vec::new()
    };
    if !failed.is_empty() {
        return Err(Error::input(
            args.out.display().to_string(),
            format!(
                "{} of {} policies failed ({}); the others' evaluations are kept in {}: fix \
                 them and run the same command again to evaluate only what is missing",
                failed.len(),
                candidates.len(),
                failed.join(", "),
                args.out.join("policies").display()
            ),
        ));
    }
    let truth_record = match &args.truth {
        Some(path) => Some(InputRecord::file(InputRole::Truth, path)?),
        None => None,
    };
    let written = Written {
        candidates,
        done: &done,
        truth: (truth.as_deref(), truth_record),
        config: record.config,
    };
    write_selection(args, written)?;
    Ok(ExitCode::SUCCESS)
}

/// A policy's evaluation from an earlier run into `out`, if there is one of this policy
/// on these `inputs` (as it records them).
fn finished(
    out: &Path,
    candidate: &NamedPolicy,
    inputs: &[InputRecord],
) -> Result<Option<Evaluation>, Error> {
    let path = evaluation_path(out, &candidate.name);
    if !path.exists() {
        return Ok(None);
    }
    let e: Evaluation = ssw::artifact::load_json(&path)?;
    Ok((e.inputs == inputs).then_some(e))
}

/// Reads a small text file.
fn read_text(path: &Path) -> Result<String, Error> {
    std::fs::read_to_string(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })
}

fn evaluation_path(out: &Path, name: &str) -> PathBuf {
    out.join("policies").join(name).join("evaluation.json")
}

/// Whether the run resumes into `out`: an existing directory resumes when its `run.json`
/// is `record`, is replaced with `force`, and is refused otherwise. Writes nothing: the
/// run claims the directory ([`claim_out`]) only once its inputs have passed their
/// checks, so a refused run leaves nothing that blocks the corrected one.
fn prepare_out(out: &Path, force: bool, record: &RunRecord) -> Result<bool, Error> {
    let path = out.join("run.json");
    let resume = !force
        && out.exists()
        && path.exists()
        && ssw::artifact::load_json::<RunRecord>(&path).is_ok_and(|r| r == *record);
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
fn claim_out(out: &Path, record: &RunRecord) -> Result<(), Error> {
    ssw::artifact::save_json(&out.join("run.json"), record)
}

/// Reads the inputs, fits what the policies share and evaluates each policy without an
/// evaluation in `done`, writing each as it finishes. Returns the names of those that
/// failed (each reported on standard error).
fn evaluate_missing(
    args: &EvaluateArgs,
    (candidates, inputs): (&[NamedPolicy], &[Vec<InputRecord>]),
    (config, record): (&ssw::checked::Checked<EvaluateConfig>, &RunRecord),
    done: &mut [Option<Evaluation>],
) -> Result<Vec<String>, Error> {
    let progress = Progress::new();
    let bars = Bars::new(&progress);
    bars.stage("reading and checking the inputs", 1);
    let read = read_inputs(args)?;
    bars.advance();
    progress.stage(&format!(
        "evaluating {} policies on {} ({} transitions)",
        candidates.len(),
        args.data.display(),
        read.log.transitions()
    ));
    let run = Missing {
        args,
        candidates,
        inputs,
        config,
        record,
        bars: &bars,
        progress: &progress,
    };
    let ReadInputs {
        task,
        log,
        warnings,
    } = read;
    let failed = match log {
        KindOfLog::Discrete(log, queries) => {
            run.evaluate(&task, (log, &queries), warnings, done)?
        }
        KindOfLog::Box(log, queries) => run.evaluate(&task, (log, &queries), warnings, done)?,
    };
    bars.finish();
    Ok(failed)
}

/// What evaluating the missing policies needs besides the log.
struct Missing<'a> {
    args: &'a EvaluateArgs,
    candidates: &'a [NamedPolicy],
    /// Per candidate, the inputs its evaluation records.
    inputs: &'a [Vec<InputRecord>],
    config: &'a ssw::checked::Checked<EvaluateConfig>,
    /// What `run.json` records once the inputs have passed their checks.
    record: &'a RunRecord,
    bars: &'a Bars<'a>,
    progress: &'a Progress,
}

impl Missing<'_> {
    fn evaluate<C: EvaluatedActions>(
        &self,
        task: &UserTask,
        (log, queries): (Log<C>, &QuerySet<C>),
        warnings: Vec<String>,
        done: &mut [Option<Evaluation>],
    ) -> Result<Vec<String>, Error> {
        let todo: Vec<usize> = (0..done.len()).filter(|&i| done[i].is_none()).collect();
        // Every missing policy is loaded and checked before anything is fitted.
        let mut policies = Vec::with_capacity(todo.len());
        for &i in &todo {
            let c = &self.candidates[i];
            let named = |e: Error| Error::config("policy", format!("{}: {e}", describe(c)));
            let p = load_candidate(self.args, task, c).map_err(named)?;
            check_policy::<C>(self.config, &p).map_err(named)?;
            policies.push(p);
        }
        claim_out(&self.args.out, self.record)?;
        let models = policies.iter().any(|p| C::acting(p).is_some());
        let shared = SharedFits::fit(task, log, (self.config, models), self.bars)?;
        let mut failed = Vec::new();
        for (n, (&i, policy)) in todo.iter().zip(&policies).enumerate() {
            let c = &self.candidates[i];
            self.progress
                .stage(&format!("policy {}/{}: {}", n + 1, todo.len(), describe(c)));
            let inputs = PolicyInputs {
                policy,
                queries,
                warnings: warnings.clone(),
            };
            match evaluate_policy(task, &shared, inputs, self.config, self.bars) {
                Ok(mut e) => {
                    e.inputs = self.inputs[i].clone();
                    let path = evaluation_path(&self.args.out, &c.name);
                    ssw::artifact::save_json(&path, &e)?;
                    let text = path.with_file_name("summary.txt");
                    ssw::artifact::write_atomic(&text, summary(&e).as_bytes())?;
                    done[i] = Some(e);
                }
                Err(e) => {
                    eprintln!("error: policy {}: {e}", describe(c));
                    failed.push(c.name.clone());
                }
            }
        }
        Ok(failed)
    }
}

/// What the selection table is made of.
struct Written<'a> {
    candidates: &'a [NamedPolicy],
    done: &'a [Option<Evaluation>],
    /// The true values and the file they came from.
    truth: (Option<&'a [f64]>, Option<InputRecord>),
    config: EvaluateConfig,
}

/// Writes `selection.json`, `selection.csv` and `selection.svg` and prints the table.
fn write_selection(args: &EvaluateArgs, written: Written<'_>) -> Result<(), Error> {
    let Written {
        candidates,
        done,
        truth: (truth, truth_record),
        config,
    } = written;
    let rows: Vec<Candidate<'_>> = candidates
        .iter()
        .zip(done)
        .filter_map(|(c, e)| {
            let e = e.as_ref()?;
            Some(Candidate {
                name: &c.name,
                evaluation: e,
                inputs: &e.inputs,
            })
        })
        .collect();
    let resampling = PolicyResampling {
        resamples: POLICY_RESAMPLES,
        level: args.interval_level,
        seed: args.seed,
        label: "evaluate/selection/policies",
    };
    let mut table = selection_table(&rows, truth, (args.top_k, args.pick_method), resampling);
    table.truth_input = truth_record;
    table.config = Some(config);
    let out = &args.out;
    ssw::artifact::save_json(&out.join("selection.json"), &table)?;
    ssw::artifact::write_atomic(&out.join("selection.csv"), table.to_csv().as_bytes())?;
    ssw::artifact::write_atomic(
        &out.join("selection.svg"),
        selection_figure(&table).as_bytes(),
    )?;
    println!();
    print!("{}", table.render());
    for (c, e) in candidates
        .iter()
        .zip(done)
        .filter_map(|(c, e)| Some((c, e.as_ref()?)))
    {
        if !e.warnings.is_empty() {
            println!(
                "{}: {} warning(s), see {}",
                c.name,
                e.warnings.len(),
                evaluation_path(out, &c.name)
                    .with_file_name("summary.txt")
                    .display()
            );
        }
    }
    println!(
        "\nwrote {} (and .csv, .svg) and policies/NAME/evaluation.json",
        out.join("selection.json").display()
    );
    Ok(())
}
