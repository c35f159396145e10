//! Several master seeds: each (seed, environment) unit runs as its own resumable run under
//! `OUT/seed-<n>/<env>/` and records its result in `run.json` there (atomically, so
//! shards sharing `OUT` never see a partial file); merging reads whichever units are
//! complete, writes each seed's report into `OUT/seed-<n>/` and the aggregate over seeds
//! into `OUT` (`aggregate.md`, `seeds_*.csv`, `figures/seeds-<env>.svg`).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use serde::{Deserialize, Serialize};
use ssw::Error;
use ssw::env::EnvId;
use ssw::experiment::seeds::{
    SeedRuns, Unit, aggregate_tables, comparison_tables, difference_figure, per_seed_csv, shard,
    strip_figure, units,
};
use ssw::experiment::{EnvRun, ExperimentConfig, Preset, run_env};
use ssw::ope::Perturbation;

use super::progress::{Bars, Progress};
use super::report_files::write_report_to;

/// What a multi-seed `reproduce` runs.
#[derive(Debug)]
pub struct Plan {
    /// The preset.
    pub preset: Preset,
    /// What makes ensemble members differ.
    pub perturbation: Perturbation,
    /// The estimators' precision.
    pub precision: ssw::nn::Precision,
    /// FQE's keep rule.
    pub fqe_keep: ssw::ope::KeepRule,
    /// The environments.
    pub envs: Vec<EnvId>,
    /// The master seeds.
    pub seeds: Vec<u64>,
    /// `(K, N)`: run only shard K of N.
    pub shard: Option<(usize, usize)>,
    /// Output directory.
    pub out: PathBuf,
    /// Policy fixtures.
    pub policies: PathBuf,
}

/// One finished unit, as stored in `seed-<n>/<env>/run.json`.
#[derive(Serialize, Deserialize)]
struct UnitFile {
    crate_version: String,
    seed: u64,
    env: EnvId,
    /// Wall time of the unit's latest run, seconds.
    wall_seconds: f64,
    /// Every run of the unit so far, oldest first (a re-run that adds rows to finished
    /// results keeps the from-scratch run's cost here). Files from before it was kept
    /// start it with their latest run.
    #[serde(default)]
    history: Vec<RunCost>,
    run: EnvRun,
}

/// What one run of a unit cost.
#[derive(Clone, Copy, Serialize, Deserialize)]
struct RunCost {
    /// Wall time, seconds.
    wall_seconds: f64,
    /// Artifacts it computed.
    computed: usize,
    /// Artifacts it loaded from earlier runs.
    reused: usize,
}

impl UnitFile {
    /// Its runs, oldest first: the history, or the latest run alone for a file from
    /// before the history was kept.
    fn runs(&self) -> Vec<RunCost> {
        if self.history.is_empty() {
            vec![RunCost {
                wall_seconds: self.wall_seconds,
                computed: self.run.computed,
                reused: self.run.reused,
            }]
        } else {
            self.history.clone()
        }
    }
}

/// Where runs with `perturbation` live under `out`: `out` itself for the paper's, else
/// `out/<perturbation>/`.
pub fn tree(out: &Path, perturbation: Perturbation) -> PathBuf {
    match perturbation {
        Perturbation::Init => out.to_path_buf(),
        p => out.join(p.name()),
    }
}

fn seed_dir(out: &Path, seed: u64) -> PathBuf {
    out.join(format!("seed-{seed}"))
}

fn unit_file(out: &Path, unit: Unit) -> PathBuf {
    seed_dir(out, unit.seed)
        .join(unit.env.name())
        .join("run.json")
}

/// Runs the plan's units (this shard's), then, without a shard, merges.
pub fn run(plan: &Plan) -> Result<ExitCode, Error> {
    let all = units(&plan.seeds, &plan.envs);
    let mine = match plan.shard {
        Some((k, n)) => shard(&all, k, n)?,
        None => all.clone(),
    };
    let progress = Progress::new();
    let names: Vec<String> = mine
        .iter()
        .map(|u| format!("seed {} {}", u.seed, u.env))
        .collect();
    progress.stage(&format!(
        "== {} units ({:?} preset){}: {}",
        mine.len(),
        plan.preset,
        plan.shard
            .map_or(String::new(), |(k, n)| format!(", shard {k}/{n}")),
        names.join(", ")
    ));
    ssw::parallel::try_map(&mine, |&unit| run_unit(plan, unit, &progress))?;
    match plan.shard {
        Some((k, n)) => {
            println!(
                "shard {k}/{n}: {} unit(s) done; when every shard is, merge with `ssw report --out {}`",
                mine.len(),
                plan.out.display()
            );
            Ok(ExitCode::SUCCESS)
        }
        None => merge(&plan.out, &plan.policies),
    }
}

/// One unit: the environment's run with that seed, its artifacts under `seed-<n>/`.
fn run_unit(plan: &Plan, unit: Unit, progress: &Progress) -> Result<(), Error> {
    let start = Instant::now();
    let config = ExperimentConfig::new(plan.preset, unit.env)
        .with_fqe_keep(plan.fqe_keep)
        .with_ensembles(plan.perturbation, plan.precision)
        .check()?;
    let bars = Bars::labelled(progress, &format!("seed {} {}: ", unit.seed, unit.env));
    let root = tree(&plan.out, plan.perturbation);
    let dir = seed_dir(&root, unit.seed);
    let run = run_env(
        unit.env,
        &config,
        &plan.policies,
        Some(&dir),
        unit.seed,
        &bars,
    );
    bars.finish();
    let path = unit_file(&root, unit);
    // An earlier run's costs, if its file is readable (a damaged one only loses them).
    let mut history =
        ssw::artifact::load_json::<UnitFile>(&path).map_or_else(|_| Vec::new(), |f| f.runs());
    let (wall_seconds, run) = (start.elapsed().as_secs_f64(), run?);
    history.push(RunCost {
        wall_seconds,
        computed: run.computed,
        reused: run.reused,
    });
    let file = UnitFile {
        crate_version: env!("CARGO_PKG_VERSION").to_string(),
        seed: unit.seed,
        env: unit.env,
        wall_seconds,
        history,
        run,
    };
    ssw::artifact::save_json(&path, &file)
}

/// What every run of each finished unit cost, as a Markdown section.
fn cost_section(found: &BTreeMap<Unit, (PathBuf, UnitFile)>) -> String {
    let mut md = String::from(
        "# What the runs cost\n\nPer unit, every run so far (a later run reuses what an earlier one \
         computed): wall seconds of each, and the artifacts it computed. Units may have run side by \
         side, so their wall times overlap.\n\n| seed | env | runs: wall s (computed) | total wall s |\n|---|---|---|---|\n",
    );
    let mut total = 0.0;
    for (unit, (_, file)) in found {
        let runs = file.runs();
        let cells: Vec<String> = runs
            .iter()
            .map(|r| format!("{:.0} ({})", r.wall_seconds, r.computed))
            .collect();
        let sum: f64 = runs.iter().map(|r| r.wall_seconds).sum();
        total += sum;
        let _ = writeln!(
            md,
            "| {} | {} | {} | {sum:.0} |",
            unit.seed,
            unit.env,
            cells.join(", ")
        );
    }
    let _ = writeln!(md, "\nSum over the units: {total:.0} s.\n");
    md
}

/// What an output directory holds of a multi-seed run.
struct Finished {
    /// Every finished unit, by (seed, environment), with its file.
    units: BTreeMap<Unit, (PathBuf, UnitFile)>,
    /// Every seed with a directory (finished or not), in order.
    seeds: Vec<u64>,
}

/// Every finished unit under `out` and every seed with a directory there.
fn finished_units(out: &Path) -> Result<Finished, Error> {
    let mut units = BTreeMap::new();
    let mut seeds = Vec::new();
    let entries = std::fs::read_dir(out).map_err(|source| Error::Io {
        path: out.to_path_buf(),
        source,
    })?;
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        let Some(seed) = name
            .strip_prefix("seed-")
            .and_then(|s| s.parse::<u64>().ok())
        else {
            continue;
        };
        seeds.push(seed);
        for env in EnvId::ALL {
            let unit = Unit { seed, env };
            let path = unit_file(out, unit);
            if path.exists() {
                let file: UnitFile = ssw::artifact::load_json(&path)?;
                units.insert(unit, (path, file));
            }
        }
    }
    seeds.sort_unstable();
    Ok(Finished { units, seeds })
}

/// Errors unless every unit has the same crate version and, per environment, the same
/// configuration.
fn check_consistent(units: &BTreeMap<Unit, (PathBuf, UnitFile)>) -> Result<(), Error> {
    let mut first_version: Option<(&Path, &str)> = None;
    let mut configs: BTreeMap<&str, (&Path, &ExperimentConfig)> = BTreeMap::new();
    for (path, f) in units.values() {
        match first_version {
            Some((p, v)) if v != f.crate_version => {
                return Err(Error::input(
                    path.display().to_string(),
                    format!(
                        "written by ssw {}, but {} by ssw {v}: merge runs of one version",
                        f.crate_version,
                        p.display()
                    ),
                ));
            }
            None => first_version = Some((path, &f.crate_version)),
            _ => {}
        }
        match configs.get(f.env.name()) {
            Some((p, c)) if **c != f.run.config => {
                return Err(Error::input(
                    path.display().to_string(),
                    format!(
                        "its {} configuration differs from {}'s: merge runs of one configuration",
                        f.env,
                        p.display()
                    ),
                ));
            }
            None => {
                configs.insert(f.env.name(), (path, &f.run.config));
            }
            _ => {}
        }
    }
    Ok(())
}

/// Merges the finished units under `out` (the paper's perturbation) and under
/// `out/bootstrap/`: each tree's seed reports and aggregate, and where both have runs, the
/// comparison of the two (`comparison.md`, `comparison_*.csv`). With both, the init
/// tree's aggregate also carries OPERA for the seeds both ran (its weights need the
/// bootstrap members; docs/method.md §15).
pub fn merge(out: &Path, policies: &Path) -> Result<ExitCode, Error> {
    let mut trees: Vec<Tree> = Vec::new();
    for perturbation in [Perturbation::Init, Perturbation::Bootstrap] {
        let root = tree(out, perturbation);
        if root.is_dir()
            && let Some(t) = load_tree(&root, perturbation)?
        {
            trees.push(t);
        }
    }
    if trees.is_empty() {
        return Err(Error::input(
            out.display().to_string(),
            "no finished unit (seed-<n>/<env>/run.json, or bootstrap/seed-<n>/...) to merge",
        ));
    }
    if trees[0].perturbation == Perturbation::Init {
        // Before OPERA is lent: the f32 tree has no bootstrap run to borrow from.
        write_precision(out, &trees[0].per_env)?;
    }
    if let [init, boot] = trees.as_mut_slice() {
        for i in &mut init.per_env {
            if let Some(b) = boot.per_env.iter().find(|b| b.env == i.env) {
                ssw::experiment::peers::lend_opera(i, b);
            }
        }
    }
    for t in &trees {
        write_tree(t, policies)?;
    }
    if let [init, boot] = trees.as_slice() {
        write_comparison(out, &init.per_env, &boot.per_env)?;
        println!("wrote {}/comparison.md (init vs bootstrap)", out.display());
    }
    Ok(ExitCode::SUCCESS)
}

/// Per environment, its finished runs in seed order.
fn seed_runs(
    found: &BTreeMap<Unit, (PathBuf, UnitFile)>,
    envs: &[EnvId],
    seeds: &[u64],
) -> Vec<SeedRuns> {
    envs.iter()
        .map(|&env| SeedRuns {
            env,
            runs: seeds
                .iter()
                .filter_map(|&seed| found.get(&Unit { seed, env }).map(|(_, f)| f.run.clone()))
                .collect(),
        })
        .collect()
}

/// With an f32 tree beside the f64 init runs (`out/f32/`, as `reproduce --precision
/// f32` writes it), `precision.md` and `precision*.csv` in `out`: the paired comparison
/// of the two over the seeds both ran, and the rule's outcome (docs/method.md §3).
fn write_precision(out: &Path, f64_envs: &[SeedRuns]) -> Result<(), Error> {
    let root = out.join("f32");
    if !root.is_dir() {
        return Ok(());
    }
    let Finished {
        units: found,
        seeds,
    } = finished_units(&root)?;
    if found.is_empty() {
        return Ok(());
    }
    let f32_envs = seed_runs(&found, &EnvId::ALL, &seeds);
    let (tables, _) = ssw::experiment::precision::precision_tables(f64_envs, &f32_envs);
    let mut md = String::from(
        "# f32 against f64 over seeds\n\nThe rule (docs/method.md §3): f32 may become the \
         default only if, for every method and environment, the 95% interval of the paired \
         difference f32 - f64 of mean MAE over the seeds both precisions ran contains 0 and \
         the mean difference is below half the f64 seed-to-seed standard deviation.\n\n",
    );
    for t in &tables {
        let _ = writeln!(md, "## {}\n\n{}", t.title, t.markdown());
        let mut csv = t.csv_header(&[]);
        t.csv_rows(&[], &mut csv);
        ssw::artifact::write_atomic(&out.join(format!("{}.csv", t.name)), csv.as_bytes())?;
    }
    ssw::artifact::write_atomic(&out.join("precision.md"), md.as_bytes())?;
    println!("wrote {}/precision.md (f32 against f64)", out.display());
    Ok(())
}

/// One perturbation's tree of units, as [`merge`] found it.
struct Tree {
    root: PathBuf,
    perturbation: Perturbation,
    found: BTreeMap<Unit, (PathBuf, UnitFile)>,
    seeds: Vec<u64>,
    /// Seeds and environments with a directory but no finished unit.
    missing: Vec<Unit>,
    /// Per environment, its finished runs in seed order.
    per_env: Vec<SeedRuns>,
}

/// One tree's finished units, checked for one version and configuration; `None` when it
/// holds none.
fn load_tree(root: &Path, perturbation: Perturbation) -> Result<Option<Tree>, Error> {
    let Finished {
        units: found,
        seeds,
    } = finished_units(root)?;
    if found.is_empty() {
        return Ok(None);
    }
    check_consistent(&found)?;
    let envs: Vec<EnvId> = EnvId::ALL
        .into_iter()
        .filter(|e| found.keys().any(|u| u.env == *e))
        .collect();
    let missing: Vec<Unit> = units(&seeds, &envs)
        .into_iter()
        .filter(|u| !found.contains_key(u))
        .collect();
    let per_env = seed_runs(&found, &envs, &seeds);
    Ok(Some(Tree {
        root: root.to_path_buf(),
        perturbation,
        found,
        seeds,
        missing,
        per_env,
    }))
}

/// One tree's seed reports, aggregate and costs (see [`merge`]).
fn write_tree(t: &Tree, policies: &Path) -> Result<(), Error> {
    let out = &t.root;
    for &seed in &t.seeds {
        let runs: Vec<EnvRun> = t
            .per_env
            .iter()
            .filter_map(|r| t.found.get(&Unit { seed, env: r.env }))
            .map(|(_, f)| f.run.clone())
            .collect();
        if !runs.is_empty() {
            write_seed(out, policies, seed, &runs)?;
        }
    }
    let version = t
        .found
        .values()
        .next()
        .map_or("", |(_, f)| f.crate_version.as_str());
    write_aggregate(out, t, version)?;
    // Wall times differ run to run: they stay out of aggregate.md, which is
    // byte-identical however the units ran.
    ssw::artifact::write_atomic(&out.join("costs.md"), cost_section(&t.found).as_bytes())?;
    for r in &t.per_env {
        let seeds: Vec<String> = r.runs.iter().map(|x| x.seed.to_string()).collect();
        println!(
            "{} ({}): {} seeds ({})",
            r.env,
            t.perturbation,
            r.runs.len(),
            seeds.join(", ")
        );
    }
    if !t.missing.is_empty() {
        let names: Vec<String> = t
            .missing
            .iter()
            .map(|u| format!("seed {} {}", u.seed, u.env))
            .collect();
        println!("missing (not yet finished): {}", names.join(", "));
    }
    println!(
        "wrote {}/aggregate.md and the seeds_*.csv tables",
        out.display()
    );
    Ok(())
}

/// `comparison.md` and `comparison_*.csv`: init vs bootstrap per environment both have.
fn write_comparison(out: &Path, init: &[SeedRuns], boot: &[SeedRuns]) -> Result<(), Error> {
    let mut md = String::from(
        "# Ensemble perturbations over seeds: initialization (the paper's) vs bootstrap\n\n\
         Each cell is a mean over seeds with its two-sided 95% Student-t interval; the \
         seeds of the two runs need not be the same.\n\n",
    );
    let mut csv: BTreeMap<&'static str, String> = BTreeMap::new();
    for i in init {
        let Some(b) = boot.iter().find(|b| b.env == i.env) else {
            continue;
        };
        if i.runs.is_empty() || b.runs.is_empty() {
            continue;
        }
        if !ssw::experiment::peers::comparable(i, b) {
            let _ = writeln!(
                md,
                "## {}\n\nNot compared: the init and bootstrap runs differ in more than \
                 their perturbation (preset or configuration).\n",
                i.env
            );
            continue;
        }
        let _ = writeln!(
            md,
            "## {} (init: {} seeds, bootstrap: {} seeds)
",
            i.env,
            i.runs.len(),
            b.runs.len()
        );
        for t in comparison_tables(i, b) {
            let _ = writeln!(
                md,
                "### {}

{}",
                t.title,
                t.markdown()
            );
            let text = csv.entry(t.name).or_insert_with(|| t.csv_header(&["env"]));
            t.csv_rows(&[i.env.name()], text);
        }
    }
    ssw::artifact::write_atomic(&out.join("comparison.md"), md.as_bytes())?;
    for (name, text) in csv {
        ssw::artifact::write_atomic(&out.join(format!("{name}.csv")), text.as_bytes())?;
    }
    Ok(())
}

/// One seed's report, CSV tables, figures and results in `seed-<n>/`.
fn write_seed(out: &Path, policies: &Path, seed: u64, runs: &[EnvRun]) -> Result<(), Error> {
    #[derive(Serialize)]
    struct SeedResults<'a> {
        crate_version: &'static str,
        seed: u64,
        runs: &'a [EnvRun],
    }
    let dir = seed_dir(out, seed);
    write_report_to(&dir, policies, runs)?;
    ssw::artifact::save_json(
        &dir.join("results.json"),
        &SeedResults {
            crate_version: env!("CARGO_PKG_VERSION"),
            seed,
            runs,
        },
    )?;
    Ok(())
}

/// `aggregate.md`, the `seeds_*.csv` tables (first column the environment) and one strip
/// figure per environment.
fn write_aggregate(out: &Path, tree: &Tree, version: &str) -> Result<(), Error> {
    let (per_env, missing) = (&tree.per_env, &tree.missing);
    let mut md = String::new();
    let _ = writeln!(md, "# SSW reproduction over seeds\n");
    let _ = writeln!(
        md,
        "Each seed is a full run of its own (its report is in `seed-<n>/report.md`); the \
         intervals are two-sided 95% Student-t intervals over seeds (n - 1 degrees of \
         freedom). ssw {version}.\n"
    );
    if !missing.is_empty() {
        let names: Vec<String> = missing
            .iter()
            .map(|u| format!("seed {} {}", u.seed, u.env))
            .collect();
        let _ = writeln!(md, "Not yet finished (left out): {}.\n", names.join(", "));
    }
    let mut csv: BTreeMap<&'static str, String> = BTreeMap::new();
    for r in per_env {
        let seeds: Vec<String> = r.runs.iter().map(|x| x.seed.to_string()).collect();
        let config = r.runs.first().map(|x| &x.config);
        let _ = writeln!(
            md,
            "## {} ({} seeds: {}; preset {:?}, {} members, {} perturbation, {})\n",
            r.env,
            r.runs.len(),
            seeds.join(", "),
            config.map_or(Preset::Full, |c| c.preset),
            config.map_or(0, |c| c.members),
            config.map_or("init", |c| c.perturbation.name()),
            config.map_or("f64", |c| c.precision.name())
        );
        // An init run's pairs have OPERA only where it was lent from the bootstrap tree.
        let lent: Vec<String> = r
            .runs
            .iter()
            .filter(|run| run.pairs.iter().any(|p| p.estimates.opera.is_some()))
            .map(|run| run.seed.to_string())
            .collect();
        if tree.perturbation == Perturbation::Init && !lent.is_empty() {
            let _ = writeln!(
                md,
                "OPERA here: each pair's weights over FQE and MB from the bootstrap run's \
                 members of the same seed (`bootstrap/`) around this run's medians \
                 (docs/method.md §15), for the seeds both ran: {}. The other seeds have \
                 none (\"-\" where no seed has it).\n",
                lent.join(", ")
            );
        }
        for t in aggregate_tables(r) {
            let _ = writeln!(md, "### {}\n\n{}", t.title, t.markdown());
            let text = csv.entry(t.name).or_insert_with(|| t.csv_header(&["env"]));
            t.csv_rows(&[r.env.name()], text);
        }
        let figure = format!("figures/seeds-{}.svg", r.env);
        ssw::artifact::write_atomic(&out.join(&figure), strip_figure(r).as_bytes())?;
        let differences = format!("figures/seeds-{}-differences.svg", r.env);
        ssw::artifact::write_atomic(&out.join(&differences), difference_figure(r).as_bytes())?;
        let _ = writeln!(
            md,
            "- [{figure}]({figure}): mean MAE per seed and method\n- [{differences}]({differences}): SSW - AVG, SSWPR - AVG and the peers per seed\n"
        );
    }
    ssw::artifact::write_atomic(&out.join("aggregate.md"), md.as_bytes())?;
    for (name, text) in csv {
        ssw::artifact::write_atomic(&out.join(format!("{name}.csv")), text.as_bytes())?;
    }
    let mut long = String::from("env,seed,pair,method,mae\n");
    for r in per_env {
        long.push_str(&per_seed_csv(r));
    }
    ssw::artifact::write_atomic(&out.join("seeds_per_seed_mae.csv"), long.as_bytes())
}
