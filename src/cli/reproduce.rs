//! `ssw reproduce`: the paper's experiment end to end, from the committed policies.
//!
//! Runs the per-environment pipeline (logged data, FQE and model-based ensembles,
//! evaluation tuples, ground truth, FQE / MB / AVG / SSW and the ORACLE and PICK
//! skylines) and writes `report.md`, `results.json` and `mae.csv` to the output
//! directory, with the fitted ensembles (reused by a rerun with the same
//! configuration). SSWPR, the ablations and the figures are not built yet; the report
//! says so.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use clap::{Args, ValueEnum};
use serde::Serialize;
use ssw::Error;
use ssw::env::EnvId;
use ssw::experiment::report::{estimates, mae_csv, markdown, summarize};
use ssw::experiment::{EnvRun, ExperimentConfig, Preset, run_env};

use super::fit_estimators::Bars;
use super::progress::Progress;

/// Arguments of `ssw reproduce`.
#[derive(Debug, Args)]
pub struct ReproduceArgs {
    /// Which configuration to run: the paper's protocol, a smoke run of a few minutes,
    /// or seconds (what the tests run).
    #[arg(long, value_enum, default_value_t = PresetArg::Full)]
    preset: PresetArg,
    /// Which environment(s).
    #[arg(long, value_enum, default_value_t = EnvChoice::All)]
    env: EnvChoice,
    /// Output directory for artifacts and the report.
    #[arg(long, default_value = "results")]
    out: PathBuf,
    /// Master seed every random stream derives from.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Directory of the policy fixtures.
    #[arg(long, default_value = "fixtures/policies")]
    policies: PathBuf,
}

/// Configuration presets (SPEC 12).
#[derive(Clone, Copy, Debug, ValueEnum)]
enum PresetArg {
    Full,
    Quick,
    Tiny,
}

/// Environments to run.
#[derive(Clone, Copy, Debug, ValueEnum)]
enum EnvChoice {
    #[value(name = "2dworld")]
    TwoDWorld,
    Mountaincar,
    All,
}

#[derive(Serialize)]
struct Results<'a> {
    crate_version: &'static str,
    seed: u64,
    threads: usize,
    wall_seconds: f64,
    runs: &'a [EnvRun],
}

/// Runs the selected environments and writes the report.
pub fn run(args: ReproduceArgs) -> Result<ExitCode, Error> {
    if let Some(n) = args.threads {
        if n == 0 {
            return Err(Error::config("threads", "must be at least 1"));
        }
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
            .map_err(|e| Error::config("threads", e.to_string()))?;
    }
    let preset = match args.preset {
        PresetArg::Full => Preset::Full,
        PresetArg::Quick => Preset::Quick,
        PresetArg::Tiny => Preset::Tiny,
    };
    let envs: Vec<EnvId> = match args.env {
        EnvChoice::TwoDWorld => vec![EnvId::TwoDWorld],
        EnvChoice::Mountaincar => vec![EnvId::MountainCar],
        EnvChoice::All => EnvId::ALL.to_vec(),
    };
    let progress = Progress::new();
    let start = Instant::now();
    let mut runs = Vec::new();
    for env in envs {
        let config = ExperimentConfig::new(preset, env);
        progress.stage(&format!("== {env} ({preset:?} preset)"));
        let bars = Bars::new(&progress);
        runs.push(run_env(
            env,
            &config,
            &args.policies,
            Some(&args.out),
            args.seed,
            &bars,
        )?);
        bars.finish();
    }
    let wall = start.elapsed().as_secs_f64();
    let results = Results {
        crate_version: env!("CARGO_PKG_VERSION"),
        seed: args.seed,
        threads: rayon::current_num_threads(),
        wall_seconds: wall,
        runs: &runs,
    };
    ssw::artifact::save_json(&args.out.join("results.json"), &results)?;
    ssw::artifact::write_atomic(&args.out.join("report.md"), markdown(&runs).as_bytes())?;
    ssw::artifact::write_atomic(&args.out.join("mae.csv"), mae_csv(&runs).as_bytes())?;
    for run in &runs {
        let est: Vec<_> = run.pairs.iter().map(estimates).collect();
        println!("\n{} : mean MAE over {} pairs", run.env, est.len());
        println!("method   mean MAE  #best  #worst  #beats both");
        for s in summarize(&est) {
            let both = s.beats_both.map_or("-".to_string(), |b| b.to_string());
            println!(
                "{:<8} {:>9.3}  {:>5}  {:>6}  {:>6}",
                s.method, s.mean_mae, s.best, s.worst, both
            );
        }
        let reused = if run.reused > 0 {
            format!(", {} ensembles reused", run.reused)
        } else {
            String::new()
        };
        let stages: Vec<String> = run
            .timings
            .iter()
            .map(|(s, t)| format!("{s} {t:.0} s"))
            .collect();
        println!("time: {}{reused}", stages.join(", "));
    }
    println!(
        "\nwrote {}/report.md, results.json, mae.csv ({wall:.0} s). Not yet built: SSWPR, the \
         ablations and the figures.",
        args.out.display()
    );
    Ok(ExitCode::SUCCESS)
}
