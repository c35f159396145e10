//! Our variants beyond the paper, beside SSW on the paper's pairs: PSSW (docs/method.md
//! §9.1), per run in `variants.csv` / `variants.md` and over seeds in `aggregate.md` and
//! `seeds_variants.csv`. They live in tables of their own so the paper's tables read as
//! before.

use std::fmt::Write as _;

use super::interval::interval;
use super::metrics::mae;
use super::pair::PairResult;
use super::results::{EnvRun, SeedRuns};
use super::table::Table;
use crate::Scalar;
use crate::estimate::Method;

/// A pair's MAE of SSW, AVG and PSSW (PSSW NaN in results from before it).
fn pair_maes(p: &PairResult) -> [Scalar; 3] {
    let e = &p.estimates;
    let pssw = e
        .pssw
        .as_deref()
        .map_or(Scalar::NAN, |v| mae(v, &p.truth.q));
    [e.mae[Method::Ssw], e.mae[Method::Avg], pssw]
}

fn cell(v: Scalar) -> String {
    if v.is_nan() {
        "-".into()
    } else {
        format!("{v:.3}")
    }
}

/// Per pair of one run: the MAE of SSW, AVG and PSSW and PSSW - SSW; the last row is the
/// mean over pairs.
pub fn variant_table(run: &EnvRun) -> Table {
    let mut t = Table::new(
        "variants",
        "PSSW beside SSW: MAE per pair (below 0: PSSW errs less)",
        &["pair", "SSW", "AVG", "PSSW", "PSSW - SSW"],
    );
    let mut sums = [0.0; 3];
    for p in &run.pairs {
        let m = pair_maes(p);
        for (s, v) in sums.iter_mut().zip(m) {
            *s += v;
        }
        let mut row = vec![p.name()];
        row.extend(m.iter().map(|&v| cell(v)));
        row.push(cell(m[2] - m[0]));
        t.rows.push(row);
    }
    let n = run.pairs.len().max(1) as Scalar;
    let mut row = vec!["mean over pairs".to_string()];
    row.extend(sums.iter().map(|&s| cell(s / n)));
    row.push(cell((sums[2] - sums[0]) / n));
    t.rows.push(row);
    t
}

/// `variants.md`: each run's [`variant_table`] under its environment's heading.
pub fn variants_markdown(runs: &[EnvRun]) -> String {
    let mut md = String::from(
        "# PSSW beside SSW\n\nPSSW is SSW with every method's instability measured against \
         the methods' pooled reference spreads (docs/method.md §9.1), a variant beyond the \
         paper; SSW is the paper's, as in `report.md`.\n",
    );
    for run in runs {
        let _ = writeln!(md, "\n## {}\n\n{}", run.env, variant_table(run).markdown());
    }
    md
}

/// Over seeds, for one environment: the mean over pairs of SSW's, AVG's and PSSW's MAE
/// and of PSSW - SSW, each as mean [95% interval] over seeds, and in how many seeds PSSW
/// errs less than SSW.
pub fn seeds_variant_table(runs: &SeedRuns) -> Table {
    let mut t = Table::new(
        "seeds_variants",
        "PSSW beside SSW over seeds: mean MAE over pairs, mean [95% interval] (docs/method.md §9.1)",
        &["SSW", "AVG", "PSSW", "PSSW - SSW", "PSSW below SSW"],
    );
    let per_seed: Vec<[Scalar; 3]> = runs
        .runs
        .iter()
        .map(|r| {
            let n = r.pairs.len().max(1) as Scalar;
            let mut sums = [0.0; 3];
            for p in &r.pairs {
                for (s, v) in sums.iter_mut().zip(pair_maes(p)) {
                    *s += v;
                }
            }
            sums.map(|s| s / n)
        })
        .collect();
    let column =
        |g: &dyn Fn(&[Scalar; 3]) -> Scalar| -> Vec<Scalar> { per_seed.iter().map(g).collect() };
    let diff = column(&|m| m[2] - m[0]);
    let with = diff.iter().filter(|d| !d.is_nan()).count();
    let below = diff.iter().filter(|&&d| d < 0.0).count();
    t.rows.push(vec![
        interval(&column(&|m| m[0])).cell(),
        interval(&column(&|m| m[1])).cell(),
        interval(&column(&|m| m[2])).cell(),
        interval(&diff).cell(),
        format!("{below} of {with} seeds"),
    ]);
    t
}
