//! The `ssw` command-line tool.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod cli;

/// Offline policy evaluation with soft stability weighting (SSW) of FQE and model-based
/// ensembles: reproduce the paper's experiments, evaluate a policy on your own logged
/// data, or combine your own estimators' ensemble predictions.
#[derive(Debug, Parser)]
#[command(name = "ssw", version, about, long_about = None)]
struct Args {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the paper's experiment end to end: tables, ablations, figures (resumable);
    /// with --seeds, over several master seeds (and --shard K/N for a cluster job array).
    Reproduce(cli::reproduce::ReproduceArgs),
    /// Merge the seeds' units that shards finished into reports and the aggregate.
    Report(cli::report::ReportArgs),
    /// Evaluate a policy on your own logged data: FQE, MB, AVG, SSW, SSWPR and PSSW estimates.
    // Boxed: its many options make it several times the size of the other commands.
    Evaluate(Box<cli::evaluate::EvaluateArgs>),
    /// Combine ensemble predictions of two or more methods by soft stability weighting.
    Combine(cli::combine::CombineArgs),
    /// Train DQN, pick two behavior and three evaluation policies, write fixtures.
    TrainPolicies(cli::train_policies::TrainPoliciesArgs),
    /// Log episodes of a policy on the true environment to a CSV file.
    Collect(cli::collect::CollectArgs),
    /// Fit one environment's FQE and model-based ensembles and report their errors.
    FitEstimators(cli::fit_estimators::FitEstimatorsArgs),
}

fn main() -> ExitCode {
    let args = Args::parse();
    let result = match args.command {
        Command::Reproduce(a) => cli::reproduce::run(a),
        Command::Report(a) => cli::report::run(a),
        Command::Combine(a) => cli::combine::run(a),
        Command::Evaluate(a) => cli::evaluate::run(*a),
        Command::TrainPolicies(a) => cli::train_policies::run(a),
        Command::Collect(a) => cli::collect::run(a),
        Command::FitEstimators(a) => cli::fit_estimators::run(a),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
