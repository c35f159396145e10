//! `ssw reproduce`: the paper's experiment end to end, from the committed policies.
//!
//! Runs the per-environment pipeline (logged data, FQE and model-based ensembles,
//! evaluation tuples, ground truth, FQE / MB / AVG / SSW / SSWPR, the ORACLE and PICK
//! skylines and the ablations) and writes to the output directory `report.md`,
//! `results.json`, one CSV per table and the SVG figures under `figures/`, beside the
//! keyed artifacts a rerun reuses (`<env>/`). With `--seeds`, each master seed is its own
//! run under `seed-<n>/` (and `--shard K/N` runs a share of the (seed, environment) units);
//! [`super::seeds`] writes each seed's report and the aggregate over seeds.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use clap::{Args, ValueEnum};
use serde::Serialize;
use ssw::Error;
use ssw::env::EnvId;
use ssw::experiment::report::console_summary;
use ssw::experiment::report_files::write_report_to;
use ssw::experiment::seeds::{Plan, parse_seeds, precision_tree, tree};
use ssw::experiment::{EnvRun, ExperimentConfig, Preset, run_env};
use ssw::nn::Precision;
use ssw::ope::{KeepRule, Perturbation};

use super::parse_from_str;
use super::progress::{Bars, Progress};

/// Arguments of `ssw reproduce`.
#[derive(Debug, Args)]
pub struct ReproduceArgs {
    /// Which configuration to run.
    #[arg(long, value_enum, default_value_t = Preset::Full)]
    preset: Preset,
    /// Which environment(s).
    #[arg(long, value_enum, default_value_t = EnvChoice::All)]
    env: EnvChoice,
    /// Output directory for artifacts and the report.
    #[arg(long, default_value = "results")]
    out: PathBuf,
    /// Master seed every random stream derives from.
    #[arg(long, default_value_t = 0, conflicts_with = "seeds")]
    seed: u64,
    /// Several master seeds: a range A..B (A up to B - 1) or a list 0,3,7.
    ///
    /// Each seed is its own run under OUT/seed-<n>/, then an aggregate report over them
    /// is written in OUT.
    #[arg(long)]
    seeds: Option<String>,
    /// Run only shard K of N (K from 0) of the (seed, environment) units.
    ///
    /// For a cluster's job array (docs/cluster.md); shards may share OUT. Merge with `ssw
    /// report --out OUT` afterwards.
    #[arg(long, requires = "seeds", value_parser = parse_shard)]
    shard: Option<(usize, usize)>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Directory of the policy fixtures.
    #[arg(long, default_value = "fixtures/policies")]
    policies: PathBuf,
    /// What makes ensemble members differ.
    ///
    /// Their random initialization alone (the paper's), or also an episode-level
    /// bootstrap resample of the training data. A
    /// bootstrap run writes under OUT/bootstrap/; with --seeds, `ssw report` compares it
    /// with the init run in OUT.
    #[arg(long, value_enum, default_value_t = Perturbation::Init)]
    perturbation: Perturbation,
    /// The precision of the estimators' networks.
    ///
    /// Training and model rollouts; data, policies, ground truth and the combinations
    /// stay f64. A run in f32 writes under
    /// OUT/f32/ (merge its seeds with `ssw report --out OUT/f32`).
    #[arg(long, value_enum, default_value_t = Precision::F64)]
    precision: Precision,
    /// Which checked network each FQE member keeps (docs/method.md §6).
    ///
    /// relative_within:1.15
    /// (the default), lowest_td (the rule before this option), relative_td, last,
    /// within:<f> or relative_within:<f>; see `ssw evaluate --help`. With any rule but
    /// lowest_td, the report's ablations add FQE keeping its lowest-TD network.
    #[arg(long, default_value = "relative_within:1.15", value_parser = parse_from_str::<KeepRule>)]
    fqe_keep: KeepRule,
}

/// `K/N` with `0 <= K < N`.
fn parse_shard(s: &str) -> Result<(usize, usize), String> {
    let (k, n) = s
        .split_once('/')
        .ok_or_else(|| format!("{s:?}: expected K/N, e.g. 0/4"))?;
    let num = |t: &str| {
        t.trim()
            .parse::<usize>()
            .map_err(|_| format!("{s:?}: {t:?} is not a number"))
    };
    let (k, n) = (num(k)?, num(n)?);
    if n == 0 || k >= n {
        return Err(format!("{s:?}: need 0 <= K < N (K counts from 0)"));
    }
    Ok((k, n))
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
    /// Peak resident memory of the process (Linux `VmHWM`), MiB.
    peak_memory_mib: Option<f64>,
    /// Wall time of writing figures and reports, seconds.
    report_seconds: f64,
    runs: &'a [EnvRun],
}

/// The process's peak resident set size in MiB, where the OS reports it (Linux).
fn peak_memory_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

/// Runs the selected environments and writes the report.
pub fn run(mut args: ReproduceArgs) -> Result<ExitCode, Error> {
    super::install_threads(args.threads)?;
    args.out = precision_tree(&args.out, args.precision);
    let (preset, precision, perturbation) = (args.preset, args.precision, args.perturbation);
    let envs: Vec<EnvId> = match args.env {
        EnvChoice::TwoDWorld => vec![EnvId::TwoDWorld],
        EnvChoice::Mountaincar => vec![EnvId::MountainCar],
        EnvChoice::All => EnvId::ALL.to_vec(),
    };
    if let Some(seeds) = &args.seeds {
        let seeds = parse_seeds(seeds)?;
        let plan = Plan {
            preset,
            perturbation,
            precision,
            fqe_keep: args.fqe_keep,
            envs,
            seeds,
            shard: args.shard,
            out: args.out.clone(),
            policies: args.policies.clone(),
        };
        return super::seeds::run(&plan);
    }
    let out = tree(&args.out, perturbation);
    let progress = Progress::new();
    let start = Instant::now();
    let runs = run_side_by_side(&args, (preset, perturbation), &envs, &progress)?;
    let t = Instant::now();
    progress.stage("== figures and reports");
    let written = write_report_to(&out, &args.policies, &runs)?;
    let report_seconds = t.elapsed().as_secs_f64();
    let wall = start.elapsed().as_secs_f64();
    let peak = peak_memory_mib();
    let results = Results {
        crate_version: env!("CARGO_PKG_VERSION"),
        seed: args.seed,
        threads: ssw::parallel::threads(),
        wall_seconds: wall,
        peak_memory_mib: peak,
        report_seconds,
        runs: &runs,
    };
    ssw::artifact::save_json(&out.join("results.json"), &results)?;
    for run in &runs {
        print!("{}", console_summary(run));
    }
    let memory = peak.map_or(String::new(), |m| format!(", peak memory {m:.0} MiB"));
    println!(
        "\nwrote {dir}/report.md, results.json, {csv} and {figures} figures in {dir}/figures ({wall:.0} s{memory}).",
        dir = out.display(),
        csv = written.csv.join(", "),
        figures = written.figures,
    );
    Ok(ExitCode::SUCCESS)
}

/// The environments' runs, side by side: each one's serial stretches (stage tails, data
/// collection) leave the cores to the other's work.
fn run_side_by_side(
    args: &ReproduceArgs,
    (preset, perturbation): (Preset, Perturbation),
    envs: &[EnvId],
    progress: &Progress,
) -> Result<Vec<EnvRun>, Error> {
    let out = tree(&args.out, perturbation);
    let names: Vec<&str> = envs.iter().map(|e| e.name()).collect();
    progress.stage(&format!(
        "== {} ({preset:?} preset), side by side",
        names.join(" and ")
    ));
    ssw::parallel::try_map(envs, |&env| {
        let config = ExperimentConfig::new(preset, env)
            .with_fqe_keep(args.fqe_keep)
            .with_ensembles(perturbation, args.precision);
        let bars = Bars::labelled(progress, &format!("{env}: "));
        let run = run_env(
            env,
            &config.check()?,
            &args.policies,
            Some(&out),
            args.seed,
            &bars,
        );
        bars.finish();
        run
    })
}
