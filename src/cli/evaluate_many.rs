//! `ssw evaluate` with several candidate policies: the arguments mapped onto the library's
//! run ([`ssw::evaluate::workflow`]: the shared fits, each policy's evaluation written as
//! it finishes, failures per policy, resuming, the selection outputs), its news shown on
//! standard error and the selection table printed.

use std::process::ExitCode;

use ssw::Error;
use ssw::evaluate::candidates::NamedPolicy;
use ssw::evaluate::workflow::{News, Run, RunEvents, SelectionSettings, evaluation_path};

use super::evaluate_args::{EvaluateArgs, config_of, input_files, load_candidate};
use super::progress::{Bars, Progress};

/// The CLI's view of a run: bars for the stages, the phases as the spinner's heading,
/// every other line and each policy's failure on standard error.
struct Shown<'a> {
    progress: &'a Progress,
    bars: Bars<'a>,
}

impl ssw::progress::Progress for Shown<'_> {
    fn stage(&self, name: &str, total: usize) {
        ssw::progress::Progress::stage(&self.bars, name, total);
    }

    fn advance(&self) {
        ssw::progress::Progress::advance(&self.bars);
    }
}

impl RunEvents for Shown<'_> {
    fn note(&self, kind: News, text: &str) {
        match kind {
            News::Phase => self.progress.stage(text),
            News::Line => eprintln!("{text}"),
        }
    }

    fn failed(&self, policy: &str, error: &Error) {
        eprintln!("error: policy {policy}: {error}");
    }
}

/// Evaluates every candidate on the log and writes the selection table.
pub(super) fn run(args: &EvaluateArgs, candidates: &[NamedPolicy]) -> Result<ExitCode, Error> {
    super::install_threads(args.threads)?;
    let config = config_of(args).check()?;
    let files = input_files(args);
    let load = |task: &ssw::env::UserTask, c: &NamedPolicy| load_candidate(args, task, c);
    let run = Run {
        out: &args.out,
        force: args.force,
        config: &config,
        files: &files,
        candidates,
        load: &load,
        truth: args.truth.as_deref(),
        selection: SelectionSettings {
            top_k: args.top_k,
            pick_method: args.pick_method,
            level: args.interval_level,
            seed: args.seed,
        },
    };
    let progress = Progress::new();
    let shown = Shown {
        progress: &progress,
        bars: Bars::new(&progress),
    };
    let outcome = run.run(&shown);
    shown.bars.finish();
    let outcome = outcome?;
    let out = &args.out;
    println!();
    print!("{}", outcome.table.render());
    for (c, e) in candidates.iter().zip(&outcome.evaluations) {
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
    Ok(ExitCode::SUCCESS)
}
