//! `ssw evaluate`: a policy's value (and any query's Q) from a user's own logged data,
//! by FQE, model-based, AVG, SSW, SSWPR and PSSW, for discrete actions or a box of continuous
//! ones (the spec says which; the log, queries and policy are read accordingly); with
//! several candidate policies, each one's evaluation and the table to choose among them
//! (`evaluate_many`).
//!
//! Every input is read and checked before anything is fitted; an existing output
//! directory is refused unless `--force` is given, and the result is written atomically.

use std::process::ExitCode;

use ssw::Error;
use ssw::data::log::Log;
use ssw::env::UserTask;
use ssw::evaluate::candidates::NamedPolicy;
use ssw::evaluate::summary::{summary, traffic};
use ssw::evaluate::{
    EvalPolicy, EvaluateConfig, EvaluateInputs, EvaluatedActions, Evaluation, evaluate,
};
use ssw::progress::Progress as _;
use ssw::states::QuerySet;

pub use super::evaluate_args::EvaluateArgs;
use super::evaluate_args::{
    KindOfLog, candidates_of, config_of, describe, input_files, load_candidate, policy_record,
    read_inputs,
};
use super::progress::{Bars, Progress};

/// Checks every input, fits, writes `evaluation.json` (or, for several policies, one per
/// policy and the selection table) and prints the summary.
pub fn run(args: EvaluateArgs) -> Result<ExitCode, Error> {
    let candidates = candidates_of(&args)?;
    let single = candidates.len() == 1
        && !candidates[0].named
        && args.policies.is_none()
        && args.truth.is_none();
    if single {
        run_single(&args, &candidates[0])
    } else {
        super::evaluate_many::run(&args, &candidates)
    }
}

/// One policy as before several could be given: OUT/evaluation.json.
fn run_single(args: &EvaluateArgs, candidate: &NamedPolicy) -> Result<ExitCode, Error> {
    let out_file = args.out.join("evaluation.json");
    if args.out.exists() && !args.force {
        return Err(Error::input(
            args.out.display().to_string(),
            "the output directory exists; pass --force to replace its evaluation.json \
             (other files there are left alone)",
        ));
    }
    super::install_threads(args.threads)?;
    let config = config_of(args).check()?;
    let progress = Progress::new();
    let bars = Bars::new(&progress);
    bars.stage("reading and checking the inputs", 1);
    let read = read_inputs(args)?;
    let policy = load_candidate(args, &read.task, candidate)?;
    let mut inputs = input_files(args).records()?;
    inputs.push(policy_record(candidate)?);
    bars.advance();
    progress.stage(&format!(
        "evaluating {} on {} ({} transitions)",
        describe(candidate),
        args.data.display(),
        read.log.transitions()
    ));
    let task = &read.task;
    let of = |warnings| (task, &policy, warnings);
    let mut result = match read.log {
        KindOfLog::Discrete(log, queries) => {
            evaluate_kind(of(read.warnings), (log, &queries), &config, &bars)?
        }
        KindOfLog::Box(log, queries) => {
            evaluate_kind(of(read.warnings), (log, &queries), &config, &bars)?
        }
    };
    bars.finish();
    result.inputs = inputs;
    ssw::artifact::save_json(&out_file, &result)?;
    print!("{}", summary(&result));
    if let Some(t) = traffic(&policy) {
        println!("{t}");
    }
    println!("\nwrote {}", out_file.display());
    Ok(ExitCode::SUCCESS)
}

/// [`evaluate`] on a log and queries of either kind of action.
fn evaluate_kind<C: EvaluatedActions>(
    (task, policy, warnings): (&UserTask, &EvalPolicy, Vec<String>),
    (log, queries): (Log<C>, &QuerySet<C>),
    config: &ssw::checked::Checked<EvaluateConfig>,
    progress: &dyn ssw::progress::Progress,
) -> Result<Evaluation, Error> {
    let inputs = EvaluateInputs {
        task,
        log,
        policy,
        queries,
        warnings,
    };
    evaluate(inputs, config, progress)
}
