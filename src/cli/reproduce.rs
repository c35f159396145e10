//! `ssw reproduce`: the paper's experiment end to end.
//!
//! The pipeline (policies, data, estimators, reports) is being built issue by issue;
//! until it lands this command says what it will do and exits with an error rather than
//! printing anything that could be mistaken for a result.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, ValueEnum};

/// Arguments of `ssw reproduce`.
#[derive(Debug, Args)]
pub struct ReproduceArgs {
    /// Which configuration to run: the paper's protocol, or a smoke run of a few minutes.
    #[arg(long, value_enum, default_value_t = Preset::Full)]
    preset: Preset,
    /// Which environment(s).
    #[arg(long, value_enum, default_value_t = EnvChoice::All)]
    env: EnvChoice,
    /// Output directory for artifacts, tables and figures.
    #[arg(long, default_value = "results")]
    out: PathBuf,
    /// Master seed every random stream derives from.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
}

/// Configuration presets (SPEC 12).
#[derive(Clone, Copy, Debug, ValueEnum)]
enum Preset {
    Full,
    Quick,
}

/// Environments to run.
#[derive(Clone, Copy, Debug, ValueEnum)]
enum EnvChoice {
    #[value(name = "2dworld")]
    TwoDWorld,
    Mountaincar,
    All,
}

/// Explains what the command will do, and fails: the pipeline is not built yet.
pub fn run(args: ReproduceArgs) -> Result<ExitCode, ssw::Error> {
    eprintln!(
        "ssw reproduce (preset {:?}, env {:?}, out {}, seed {}, threads {:?}) will: load the \
         committed DQN policies, collect 1000 logged episodes per behavior policy, fit 5-member \
         FQE and model-based ensembles, compute ground truth on 500 evaluation tuples per pair, \
         and report FQE, MB, AVG, SSW, SSWPR, ORACLE and PICK with tables and figures.",
        args.preset,
        args.env,
        args.out.display(),
        args.seed,
        args.threads
    );
    eprintln!(
        "error: not yet built: the environments, policies and estimators this command runs are \
         still in progress (see the project's open issues). Nothing was written."
    );
    Ok(ExitCode::from(2))
}
