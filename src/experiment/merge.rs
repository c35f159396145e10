//! Merging a run over seeds: whichever (seed, environment) units under `OUT` (the
//! paper's perturbation) and `OUT/bootstrap/` are finished, into each seed's report in
//! `seed-<n>/`, each tree's aggregate over seeds (`aggregate.md`, `seeds_*.csv`,
//! `figures/seeds-<env>*.svg`) and what its units cost (`costs.md`); where both trees have
//! runs, their comparison (`comparison.md`, `comparison_*.csv`); and with an f32 tree
//! beside the f64 one (`OUT/f32/`), the precision rule's table (`precision.md`).
//! Units of one tree must share the crate version and, per environment, the
//! configuration.

use std::collections::BTreeMap;
use std::fmt::{self, Write as _};
use std::path::{Path, PathBuf};

use serde::Serialize;

use super::aggregate::{aggregate_tables, difference_figure, per_seed_csv, strip_figure};
use super::comparison::comparison_tables;
use super::config::{ExperimentConfig, Preset};
use super::peers::{comparable, lend_opera};
use super::precision::precision_tables;
use super::report_files::write_report_to;
use super::results::{EnvRun, SeedRuns};
use super::seeds::{Unit, UnitFile, seed_dir, tree, unit_file, units};
use crate::artifact::{load_json, save_json, write_atomic};
use crate::env::EnvId;
use crate::ope::Perturbation;
use crate::{Error, Result};

/// What [`merge`] found and wrote, for the caller to show.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MergeReport {
    /// `precision.md`, if an f32 tree was compared with the f64 one.
    pub precision: Option<PathBuf>,
    /// Each tree merged, the paper's perturbation first.
    pub trees: Vec<TreeReport>,
    /// `comparison.md`, if both perturbations had runs.
    pub comparison: Option<PathBuf>,
}

/// One merged tree: where, which perturbation, each environment's seeds, and the units
/// with a directory but no result yet.
#[derive(Clone, Debug, PartialEq)]
pub struct TreeReport {
    /// The tree's directory.
    pub root: PathBuf,
    /// Its perturbation.
    pub perturbation: Perturbation,
    /// Per environment, the seeds merged.
    pub seeds: Vec<(EnvId, Vec<u64>)>,
    /// Units not yet finished (left out).
    pub missing: Vec<Unit>,
}

impl fmt::Display for MergeReport {
    /// The lines `ssw report` prints: what was merged and written.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if let Some(p) = &self.precision {
            writeln!(f, "wrote {} (f32 against f64)", p.display())?;
        }
        for t in &self.trees {
            for (env, seeds) in &t.seeds {
                let list: Vec<String> = seeds.iter().map(u64::to_string).collect();
                writeln!(
                    f,
                    "{env} ({}): {} seeds ({})",
                    t.perturbation,
                    seeds.len(),
                    list.join(", ")
                )?;
            }
            if !t.missing.is_empty() {
                let names: Vec<String> = t
                    .missing
                    .iter()
                    .map(|u| format!("seed {} {}", u.seed, u.env))
                    .collect();
                writeln!(f, "missing (not yet finished): {}", names.join(", "))?;
            }
            writeln!(
                f,
                "wrote {}/aggregate.md and the seeds_*.csv tables",
                t.root.display()
            )?;
        }
        if let Some(p) = &self.comparison {
            writeln!(f, "wrote {} (init vs bootstrap)", p.display())?;
        }
        Ok(())
    }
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
fn finished_units(out: &Path) -> Result<Finished> {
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
                let file: UnitFile = load_json(&path)?;
                units.insert(unit, (path, file));
            }
        }
    }
    seeds.sort_unstable();
    Ok(Finished { units, seeds })
}

/// Errors unless every unit has the same crate version and, per environment, the same
/// configuration.
fn check_consistent(units: &BTreeMap<Unit, (PathBuf, UnitFile)>) -> Result<()> {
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
///
/// # Errors
/// If `out` holds no finished unit, a unit file cannot be read, the units of a tree
/// differ in crate version or configuration, or a report cannot be written.
pub fn merge(out: &Path, policies: &Path) -> Result<MergeReport> {
    let mut report = MergeReport::default();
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
        report.precision = write_precision(out, &trees[0].per_env)?;
    }
    if let [init, boot] = trees.as_mut_slice() {
        for i in &mut init.per_env {
            if let Some(b) = boot.per_env.iter().find(|b| b.env == i.env) {
                lend_opera(i, b);
            }
        }
    }
    for t in &trees {
        write_tree(t, policies)?;
        report.trees.push(t.report());
    }
    if let [init, boot] = trees.as_slice() {
        write_comparison(out, &init.per_env, &boot.per_env)?;
        report.comparison = Some(out.join("comparison.md"));
    }
    Ok(report)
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
/// of the two over the seeds both ran, and the rule's outcome (docs/method.md §3); the
/// path of `precision.md` if written.
fn write_precision(out: &Path, f64_envs: &[SeedRuns]) -> Result<Option<PathBuf>> {
    let root = out.join("f32");
    if !root.is_dir() {
        return Ok(None);
    }
    let Finished {
        units: found,
        seeds,
    } = finished_units(&root)?;
    if found.is_empty() {
        return Ok(None);
    }
    let f32_envs = seed_runs(&found, &EnvId::ALL, &seeds);
    let (tables, _) = precision_tables(f64_envs, &f32_envs);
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
        write_atomic(&out.join(format!("{}.csv", t.name)), csv.as_bytes())?;
    }
    let path = out.join("precision.md");
    write_atomic(&path, md.as_bytes())?;
    Ok(Some(path))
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

impl Tree {
    /// What the caller is told of this tree.
    fn report(&self) -> TreeReport {
        TreeReport {
            root: self.root.clone(),
            perturbation: self.perturbation,
            seeds: self
                .per_env
                .iter()
                .map(|r| (r.env, r.runs.iter().map(|x| x.seed).collect()))
                .collect(),
            missing: self.missing.clone(),
        }
    }
}

/// One tree's finished units, checked for one version and configuration; `None` when it
/// holds none.
fn load_tree(root: &Path, perturbation: Perturbation) -> Result<Option<Tree>> {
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
fn write_tree(t: &Tree, policies: &Path) -> Result<()> {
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
    write_atomic(&out.join("costs.md"), cost_section(&t.found).as_bytes())
}

/// `comparison.md` and `comparison_*.csv`: init vs bootstrap per environment both have.
fn write_comparison(out: &Path, init: &[SeedRuns], boot: &[SeedRuns]) -> Result<()> {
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
        if !comparable(i, b) {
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
    write_atomic(&out.join("comparison.md"), md.as_bytes())?;
    for (name, text) in csv {
        write_atomic(&out.join(format!("{name}.csv")), text.as_bytes())?;
    }
    Ok(())
}

/// One seed's report, CSV tables, figures and results in `seed-<n>/`.
fn write_seed(out: &Path, policies: &Path, seed: u64, runs: &[EnvRun]) -> Result<()> {
    #[derive(Serialize)]
    struct SeedResults<'a> {
        crate_version: &'static str,
        seed: u64,
        runs: &'a [EnvRun],
    }
    let dir = seed_dir(out, seed);
    write_report_to(&dir, policies, runs)?;
    save_json(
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
fn write_aggregate(out: &Path, tree: &Tree, version: &str) -> Result<()> {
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
        write_atomic(&out.join(&figure), strip_figure(r).as_bytes())?;
        let differences = format!("figures/seeds-{}-differences.svg", r.env);
        write_atomic(&out.join(&differences), difference_figure(r).as_bytes())?;
        let _ = writeln!(
            md,
            "- [{figure}]({figure}): mean MAE per seed and method\n- [{differences}]({differences}): SSW - AVG, SSWPR - AVG and the peers per seed\n"
        );
    }
    write_atomic(&out.join("aggregate.md"), md.as_bytes())?;
    for (name, text) in csv {
        write_atomic(&out.join(format!("{name}.csv")), text.as_bytes())?;
    }
    let mut long = String::from("env,seed,pair,method,mae\n");
    for r in per_env {
        long.push_str(&per_seed_csv(r));
    }
    write_atomic(&out.join("seeds_per_seed_mae.csv"), long.as_bytes())
}
