//! Init against bootstrap members over seeds (docs/method.md §8): per pair the
//! stability-error agreement and the saturation of `u` at 1, per pair and method the MAE,
//! and SSW / AVG of the mean MAE, each as a mean over seeds with its interval; then OPERA
//! beside SSW ([`super::peers`], §15).

use super::aggregate::{pair_mean, per_seed};
use super::analysis::{Agreement, PairEstimates, agreement, estimates};
use super::interval::{Interval, interval};
use super::results::SeedRuns;
use super::table::Table;
use crate::Scalar;
use crate::estimate::Method;

/// Init vs bootstrap for one environment (docs/method.md §8): per pair the
/// stability-error agreement and the saturation of `u` at 1, and per pair and method the
/// MAE, each as a mean over seeds with its interval; then SSW / AVG of the mean MAE; then
/// OPERA beside SSW ([`super::peers`], §15).
///
/// Empty when either side has no run.
pub fn comparison_tables(init: &SeedRuns, boot: &SeedRuns) -> Vec<Table> {
    if init.runs.is_empty() || boot.runs.is_empty() {
        return Vec::new();
    }
    let (is, bs) = (per_seed(init), per_seed(boot));
    let mut tables = vec![
        agreement_comparison(init, boot),
        mae_comparison(&is, &bs),
        ratio_comparison(&is, &bs),
    ];
    tables.extend(super::peers::opera_tables(init, boot));
    tables
}

/// Per pair: stability-error agreement and `u` saturated at 1, init vs bootstrap.
fn agreement_comparison(init: &SeedRuns, boot: &SeedRuns) -> Table {
    let (ia, ba) = (agreements(init), agreements(boot));
    let mut t = Table::new(
        "comparison_agreement",
        "Stability-error agreement (Table 7) and u saturated at 1, init vs bootstrap",
        &[
            "pair",
            "agreement init",
            "agreement bootstrap",
            "FQE u=1 init",
            "FQE u=1 bootstrap",
            "MB u=1 init",
            "MB u=1 bootstrap",
        ],
    );
    let pairs = ia.first().map_or(0, Vec::len);
    for i in 0..pairs {
        let col = |a: &[Vec<Agreement>], g: &dyn Fn(&Agreement) -> Scalar| {
            let v: Vec<Scalar> = a
                .iter()
                .map(|s| g(&s[i]))
                .filter(|x| x.is_finite())
                .collect();
            interval(&v).cell()
        };
        let agreement = |a: &Agreement| a.agreement;
        let (fqe1, mb1) = (
            |a: &Agreement| a.saturated[0][1],
            |a: &Agreement| a.saturated[1][1],
        );
        t.rows.push(vec![
            ia[0][i].pair.clone(),
            col(&ia, &agreement),
            col(&ba, &agreement),
            col(&ia, &fqe1),
            col(&ba, &fqe1),
            col(&ia, &mb1),
            col(&ba, &mb1),
        ]);
    }
    t
}

/// Per pair and method (and the mean over pairs): the MAE, init vs bootstrap.
fn mae_comparison(is: &[Vec<PairEstimates>], bs: &[Vec<PairEstimates>]) -> Table {
    let mut m = Table::new(
        "comparison_mae",
        "MAE per pair and method, init vs bootstrap",
        &["pair", "method", "init", "bootstrap"],
    );
    let rows = is.first().map_or(0, Vec::len);
    for i in 0..=rows {
        for k in Method::COMPETING {
            let of = |seeds: &[Vec<PairEstimates>]| -> Interval {
                let v: Vec<Scalar> = seeds
                    .iter()
                    .map(|s| match s.get(i) {
                        Some(p) => p.mae[k],
                        None => pair_mean(s, |p| p.mae[k]),
                    })
                    .collect();
                interval(&v)
            };
            let pair = is[0]
                .get(i)
                .map_or("mean over pairs".to_string(), |p| p.pair.clone());
            m.rows
                .push(vec![pair, k.to_string(), of(is).cell(), of(bs).cell()]);
        }
    }
    m
}

/// SSW / AVG of the mean MAE over pairs, init vs bootstrap.
fn ratio_comparison(is: &[Vec<PairEstimates>], bs: &[Vec<PairEstimates>]) -> Table {
    let ratio = |seeds: &[Vec<PairEstimates>]| {
        let v: Vec<Scalar> = seeds
            .iter()
            .map(|s| pair_mean(s, |p| p.mae[Method::Ssw]) / pair_mean(s, |p| p.mae[Method::Avg]))
            .collect();
        interval(&v).cell()
    };
    let mut r = Table::new(
        "comparison_ratio",
        "SSW / AVG of the mean MAE over pairs, per seed",
        &["init", "bootstrap"],
    );
    r.rows.push(vec![ratio(is), ratio(bs)]);
    r
}

/// Per run (seed), every pair's stability-error agreement.
fn agreements(runs: &SeedRuns) -> Vec<Vec<Agreement>> {
    runs.runs
        .iter()
        .map(|r| {
            r.pairs
                .iter()
                .map(|p| agreement(p, &estimates(p)))
                .collect()
        })
        .collect()
}
