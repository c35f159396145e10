//! Which precision the default should be, decided on seeds (docs/method.md §3): for every
//! method and environment, the paired difference f32 - f64 of mean MAE over the seeds
//! both precisions ran, with its 95% interval, beside the f64 seed-to-seed standard
//! deviation of that method. The rule: f32 may become the default only if every paired
//! interval contains 0 and every |mean difference| is below half that standard deviation.

use super::analysis::{estimates, summarize};
use super::interval::interval;
use super::results::{EnvRun, SeedRuns};
use super::table::Table;
use crate::Scalar;
use crate::estimate::{Method, MethodMap};

/// One method's row of the comparison.
struct Row {
    method: Method,
    /// Per common seed: f32's mean MAE over pairs minus f64's.
    differences: Vec<Scalar>,
    /// f64's mean MAE over pairs on the same seeds.
    f64_values: Vec<Scalar>,
}

impl Row {
    /// Sample standard deviation of f64's values over the seeds (NaN below two).
    fn f64_std(&self) -> Scalar {
        let n = self.f64_values.len();
        if n < 2 {
            return Scalar::NAN;
        }
        let m = self.f64_values.iter().sum::<Scalar>() / n as Scalar;
        let ss: Scalar = self.f64_values.iter().map(|v| (v - m).powi(2)).sum();
        (ss / (n - 1) as Scalar).sqrt()
    }

    /// Whether the rule holds for this row: the interval contains 0 and the mean
    /// difference is below half the f64 standard deviation in size.
    fn meets_rule(&self) -> bool {
        let i = interval(&self.differences);
        i.lo <= 0.0 && i.hi >= 0.0 && i.mean.abs() < 0.5 * self.f64_std()
    }
}

/// Each method's mean MAE over pairs in `run`.
fn method_means(run: &EnvRun) -> MethodMap<Scalar> {
    let est: Vec<_> = run.pairs.iter().map(estimates).collect();
    summarize(&est).map(|_, s| s.mean_mae)
}

/// The rows of one environment over the seeds both runs have (methods neither ran, such
/// as OPERA in init runs, are left out).
fn rows(f64_runs: &SeedRuns, f32_runs: &SeedRuns) -> (Vec<u64>, Vec<Row>) {
    let mut seeds = Vec::new();
    let mut per_seed: Vec<(MethodMap<Scalar>, MethodMap<Scalar>)> = Vec::new();
    for a in &f64_runs.runs {
        if let Some(b) = f32_runs.runs.iter().find(|b| b.seed == a.seed) {
            seeds.push(a.seed);
            per_seed.push((method_means(a), method_means(b)));
        }
    }
    let rows = Method::PAPER
        .into_iter()
        .map(|m| Row {
            method: m,
            differences: per_seed.iter().map(|(a, b)| b[m] - a[m]).collect(),
            f64_values: per_seed.iter().map(|(a, _)| a[m]).collect(),
        })
        .filter(|r| r.differences.iter().all(|d| d.is_finite()) && !r.differences.is_empty())
        .collect();
    (seeds, rows)
}

/// The comparison table per environment both precisions ran and the rule's outcome
/// (whether f32 may become the default, with the rows that fail it).
pub fn precision_tables(f64_envs: &[SeedRuns], f32_envs: &[SeedRuns]) -> (Vec<Table>, bool) {
    let mut t = Table::new(
        "precision",
        "f32 against f64 over seeds: paired difference of mean MAE (f32 - f64) and the rule",
        &[
            "env",
            "method",
            "seeds",
            "f32 - f64, mean [95% interval]",
            "f64 seed-to-seed std",
            "half of it",
            "rule met",
        ],
    );
    let mut failing = Vec::new();
    let mut any = false;
    for a in f64_envs {
        let Some(b) = f32_envs.iter().find(|b| b.env == a.env) else {
            continue;
        };
        let (seeds, rows) = rows(a, b);
        for r in &rows {
            any = true;
            let ok = r.meets_rule();
            if !ok {
                failing.push(format!("{} {}", a.env, r.method));
            }
            let std = r.f64_std();
            let list: Vec<String> = seeds.iter().map(u64::to_string).collect();
            t.rows.push(vec![
                a.env.to_string(),
                r.method.to_string(),
                list.join(" "),
                interval(&r.differences).cell(),
                format!("{std:.3}"),
                format!("{:.3}", 0.5 * std),
                if ok { "yes" } else { "no" }.to_string(),
            ]);
        }
    }
    let f32_wins = any && failing.is_empty();
    let mut outcome = Table::new(
        "precision_outcome",
        "The precision rule's outcome",
        &["outcome", "rows failing the rule"],
    );
    outcome.rows.push(vec![
        if !any {
            "no seed ran in both precisions".to_string()
        } else if f32_wins {
            "f32 may become the default: every interval contains 0 and every difference is below half the f64 seed-to-seed std".to_string()
        } else {
            "f64 stays the default".to_string()
        },
        if failing.is_empty() {
            "none".to_string()
        } else {
            failing.join(", ")
        },
    ]);
    (vec![t, outcome], f32_wins)
}
