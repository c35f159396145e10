//! Several master seeds (docs/method.md §11): the work units of a run over seeds, which
//! of them a shard does, the seed list a user gives, and each unit's run and record.
//!
//! A run of many seeds is split into work units, one per (seed, environment); shard `k`
//! of `n` does the units whose position in seed-major order is `k` modulo `n`, so every
//! unit is done by exactly one shard and no two shards share an artifact. Each unit runs
//! as its own resumable run under `OUT/seed-<n>/<env>/` and records its result in
//! `run.json` there ([`UnitFile`], written atomically, so shards sharing `OUT` never see
//! a partial file); [`super::merge`] reads whichever units are complete.

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::config::{ExperimentConfig, Preset};
use super::pipeline::run_env;
use super::results::EnvRun;
use crate::env::EnvId;
use crate::nn::Precision;
use crate::ope::{KeepRule, Perturbation};
use crate::progress::Progress;
use crate::{Error, Result};

/// One work unit: a master seed and an environment.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Unit {
    /// The master seed.
    pub seed: u64,
    /// The environment.
    pub env: EnvId,
}

/// Every unit of `seeds` x `envs`, seed-major (the order shards are assigned in).
pub fn units(seeds: &[u64], envs: &[EnvId]) -> Vec<Unit> {
    seeds
        .iter()
        .flat_map(|&seed| envs.iter().map(move |&env| Unit { seed, env }))
        .collect()
}

/// The units shard `k` (0-based) of `n` does: those at positions `k, k + n, k + 2n, ...`.
pub fn shard(units: &[Unit], k: usize, n: usize) -> Result<Vec<Unit>> {
    if n == 0 || k >= n {
        return Err(Error::config(
            "shard",
            format!("{k}/{n}: need 0 <= K < N (K counts from 0, as Slurm array task ids do)"),
        ));
    }
    Ok(units.iter().skip(k).step_by(n).copied().collect())
}

/// Parses a seed list: `A..B` (A up to B - 1), or comma-separated seeds.
pub fn parse_seeds(s: &str) -> Result<Vec<u64>> {
    let bad = |why: String| Error::config("seeds", format!("{s:?}: {why}"));
    let num = |t: &str| {
        t.trim()
            .parse::<u64>()
            .map_err(|_| bad(format!("{t:?} is not a non-negative integer")))
    };
    let seeds: Vec<u64> = match s.split_once("..") {
        Some((a, b)) => {
            let (a, b) = (num(a)?, num(b)?);
            if a >= b {
                return Err(bad("an empty range (A..B runs A up to B - 1)".into()));
            }
            (a..b).collect()
        }
        None => s.split(',').map(num).collect::<Result<_>>()?,
    };
    let mut sorted = seeds.clone();
    sorted.sort_unstable();
    sorted.dedup();
    if sorted.len() != seeds.len() {
        return Err(bad("a seed is listed twice".into()));
    }
    Ok(seeds)
}

/// What a run over several seeds runs.
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    /// The preset.
    pub preset: Preset,
    /// What makes ensemble members differ.
    pub perturbation: Perturbation,
    /// The estimators' precision.
    pub precision: Precision,
    /// FQE's keep rule.
    pub fqe_keep: KeepRule,
    /// The environments.
    pub envs: Vec<EnvId>,
    /// The master seeds.
    pub seeds: Vec<u64>,
    /// `(K, N)`: run only shard K of N.
    pub shard: Option<(usize, usize)>,
    /// Output directory (the precision's tree; the perturbation's is [`tree`] of it).
    pub out: PathBuf,
    /// Policy fixtures.
    pub policies: PathBuf,
}

impl Plan {
    /// The units this plan runs: all of them, or its shard's.
    ///
    /// # Errors
    /// If the shard is not `0 <= K < N`.
    pub fn units(&self) -> Result<Vec<Unit>> {
        let all = units(&self.seeds, &self.envs);
        match self.shard {
            Some((k, n)) => shard(&all, k, n),
            None => Ok(all),
        }
    }

    /// The checked configuration of `env`'s runs.
    ///
    /// # Errors
    /// As [`ExperimentConfig::check`].
    pub fn config(&self, env: EnvId) -> Result<crate::checked::Checked<ExperimentConfig>> {
        ExperimentConfig::new(self.preset, env)
            .with_fqe_keep(self.fqe_keep)
            .with_ensembles(self.perturbation, self.precision)
            .check()
    }
}

/// One finished unit, as stored in `seed-<n>/<env>/run.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct UnitFile {
    /// The version of ssw that wrote it.
    pub crate_version: String,
    /// The master seed.
    pub seed: u64,
    /// The environment.
    pub env: EnvId,
    /// Wall time of the unit's latest run, seconds.
    pub wall_seconds: f64,
    /// Every run of the unit so far, oldest first (a re-run that adds rows to finished
    /// results keeps the from-scratch run's cost here). Files from before it was kept
    /// start it with their latest run.
    #[serde(default)]
    pub history: Vec<RunCost>,
    /// The unit's results.
    pub run: EnvRun,
}

/// What one run of a unit cost.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunCost {
    /// Wall time, seconds.
    pub wall_seconds: f64,
    /// Artifacts it computed.
    pub computed: usize,
    /// Artifacts it loaded from earlier runs.
    pub reused: usize,
}

impl UnitFile {
    /// Its runs, oldest first: the history, or the latest run alone for a file from
    /// before the history was kept.
    pub fn runs(&self) -> Vec<RunCost> {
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

/// Where a run in `precision` writes under `out`: `out` itself for the default, else
/// `out/<precision>/` (so runs in the two precisions never share artifacts).
pub fn precision_tree(out: &Path, precision: Precision) -> PathBuf {
    if precision.is_default() {
        out.to_path_buf()
    } else {
        out.join(precision.name())
    }
}

/// `seed-<n>/` under `out`.
pub fn seed_dir(out: &Path, seed: u64) -> PathBuf {
    out.join(format!("seed-{seed}"))
}

/// Where `unit` records its result under `out`: `seed-<n>/<env>/run.json`.
pub fn unit_file(out: &Path, unit: Unit) -> PathBuf {
    seed_dir(out, unit.seed)
        .join(unit.env.name())
        .join("run.json")
}

/// Runs one unit of `plan` (the environment's run with that seed, its artifacts under
/// `seed-<n>/` of the perturbation's tree) and records it in its [`UnitFile`], keeping
/// the costs of the unit's earlier runs.
///
/// # Errors
/// If the run fails or its file cannot be written.
pub fn run_unit(plan: &Plan, unit: Unit, progress: &dyn Progress) -> Result<()> {
    let start = Instant::now();
    let config = plan.config(unit.env)?;
    let root = tree(&plan.out, plan.perturbation);
    let dir = seed_dir(&root, unit.seed);
    let run = run_env(
        unit.env,
        &config,
        &plan.policies,
        Some(&dir),
        unit.seed,
        progress,
    )?;
    let path = unit_file(&root, unit);
    // An earlier run's costs, if its file is readable (a damaged one only loses them).
    let mut history =
        crate::artifact::load_json::<UnitFile>(&path).map_or_else(|_| Vec::new(), |f| f.runs());
    let wall_seconds = start.elapsed().as_secs_f64();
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
    crate::artifact::save_json(&path, &file)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every unit is done by exactly one shard, whatever the shard count.
    #[test]
    fn shards_cover_every_unit_exactly_once() {
        let all = units(&[0, 1, 2, 3, 4], &EnvId::ALL);
        assert_eq!(all.len(), 10);
        for n in 1..=8 {
            let mut seen: Vec<Unit> = (0..n).flat_map(|k| shard(&all, k, n).unwrap()).collect();
            assert_eq!(seen.len(), all.len(), "N = {n}");
            seen.sort();
            let mut want = all.clone();
            want.sort();
            assert_eq!(seen, want, "N = {n}");
            // Deterministic: the same call gives the same units.
            assert_eq!(
                shard(&all, n - 1, n).unwrap(),
                shard(&all, n - 1, n).unwrap()
            );
        }
        assert!(shard(&all, 3, 3).is_err());
        assert!(shard(&all, 0, 0).is_err());
    }

    #[test]
    fn seed_lists_and_ranges() {
        assert_eq!(parse_seeds("0..5").unwrap(), vec![0, 1, 2, 3, 4]);
        assert_eq!(parse_seeds("3,0,7").unwrap(), vec![3, 0, 7]);
        assert_eq!(parse_seeds("4").unwrap(), vec![4]);
        for bad in ["5..5", "a..3", "1,1", "", "-1"] {
            assert!(parse_seeds(bad).is_err(), "{bad}");
        }
    }
}
