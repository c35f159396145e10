//! `ssw fit-estimators`: one environment's FQE and model-based ensembles, fitted on the
//! logged data of both behavior policies, with per-pair errors against ground truth.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use clap::Args;
use ssw::Error;
use ssw::env::EnvId;
use ssw::experiment::report::estimator_errors;
use ssw::experiment::seeds::precision_tree;
use ssw::experiment::{ExperimentConfig, Preset, run_env};
use ssw::nn::Precision;

use super::progress::{Bars, Progress};

/// Arguments of `ssw fit-estimators`.
#[derive(Debug, Args)]
pub struct FitEstimatorsArgs {
    /// Environment: 2dworld or mountaincar.
    #[arg(long, value_parser = |s: &str| EnvId::parse(s).map_err(|e| e.to_string()))]
    env: EnvId,
    /// Scale: the paper's protocol, a few-minute smoke run, or seconds.
    #[arg(long, value_enum, default_value_t = Preset::Full)]
    preset: Preset,
    /// Master seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output directory: fitted ensembles (reused by a rerun with the same
    /// configuration) and `<env>/estimators.json`.
    #[arg(long, default_value = "results")]
    out: PathBuf,
    /// Directory of the policy fixtures.
    #[arg(long, default_value = "fixtures/policies")]
    policies: PathBuf,
    /// Members per ensemble (default: the preset's).
    #[arg(long)]
    members: Option<usize>,
    /// The precision of the estimators' networks; f32 writes under OUT/f32/.
    #[arg(long, value_enum, default_value_t = Precision::F64)]
    precision: Precision,
}

/// Fits, evaluates, prints, writes.
pub fn run(mut args: FitEstimatorsArgs) -> Result<ExitCode, Error> {
    args.out = precision_tree(&args.out, args.precision);
    let preset = args.preset;
    let mut config = ExperimentConfig {
        precision: args.precision,
        ..ExperimentConfig::new(preset, args.env)
    };
    if let Some(m) = args.members {
        config.members = m;
    }
    let config = config.check()?;
    let progress = Progress::new();
    let bars = Bars::new(&progress);
    let start = Instant::now();
    let run = run_env(
        args.env,
        &config,
        &args.policies,
        Some(&args.out),
        args.seed,
        &bars,
    )?;
    bars.finish();
    let wall = start.elapsed().as_secs_f64();
    println!(
        "{} ({:?} preset, {} members, seed {})",
        args.env, preset, config.members, args.seed
    );
    print!("{}", estimator_errors(&run));
    for (stage, secs) in &run.timings {
        println!("time {stage}: {secs:.1} s");
    }
    println!(
        "total {wall:.1} s ({} artifacts reused from {}, {} computed)",
        run.reused,
        args.out.display(),
        run.computed
    );
    let path = args.out.join(args.env.name()).join("estimators.json");
    ssw::artifact::save_json(&path, &run)?;
    println!("wrote {}", path.display());
    Ok(ExitCode::SUCCESS)
}
