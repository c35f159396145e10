//! OPERA beside SSW over seeds (docs/method.md §15): for each seed run in both
//! perturbations, each pair's OPERA weights over FQE and MB from the bootstrap run's
//! members' policy values around the init run's medians, applied to the init run's
//! tuple medians; the MAE that gives against SSW's, and the claim "SSW below OPERA on
//! mean MAE" judged on the interval over seeds; and lending the init run those weights
//! ([`lend_opera`]), so its tables carry an `OPERA` row. (Within one bootstrap run the
//! weights come from its own members, [`super::pair::opera_of`].)

use super::config::ExperimentConfig;
use super::interval::{Interval, interval};
use super::metrics::mae;
use super::pair::{PairResult, opera_of};
use super::results::{EnvRun, SeedRuns};
use super::table::Table;
use crate::Scalar;
use crate::estimate::opera::weighted_medians;
use crate::estimate::{Method, query_medians};

/// Whether an init and a bootstrap run of one environment may be compared: their
/// configurations differ in nothing but the perturbation (and whether BVFT ran, which
/// changes no other estimate).
pub fn comparable(init: &SeedRuns, boot: &SeedRuns) -> bool {
    let (Some(ri), Some(rb)) = (init.runs.first(), boot.runs.first()) else {
        return false;
    };
    let (ci, cb) = (&ri.config, &rb.config);
    init.env == boot.env
        && ExperimentConfig {
            perturbation: ci.perturbation,
            bvft_transitions: ci.bvft_transitions,
            ..cb.clone()
        } == *ci
}

/// Gives each init run's pairs the OPERA of the bootstrap run of the same seed: weights
/// from the bootstrap members' policy values around the init run's medians
/// (docs/method.md §15), so the init tree's tables carry an `OPERA` row (the same numbers
/// as `comparison_opera.csv`). Pairs already with OPERA, or whose bootstrap pair has no
/// member values, are left as they are; nothing is lent unless the two runs are
/// [`comparable`].
pub fn lend_opera(init: &mut SeedRuns, boot: &SeedRuns) {
    if !comparable(init, boot) {
        return;
    }
    for run in &mut init.runs {
        let Some(b) = boot.runs.iter().find(|r| r.seed == run.seed) else {
            continue;
        };
        for p in run.pairs.iter_mut().filter(|p| p.estimates.opera.is_none()) {
            let Some(q) = b.pair(p.behavior, p.policy) else {
                continue;
            };
            p.estimates.opera = opera_of(&p.estimates.values, &q.estimates.values);
        }
    }
}

/// One pair of one seed under OPERA.
struct OperaPair {
    pair: String,
    /// Weight on FQE (MB's is `1 - alpha`).
    alpha: Scalar,
    /// OPERA's MAE on the tuples.
    mae: Scalar,
    /// SSW's MAE on the tuples (the init run's).
    ssw: Scalar,
    /// `|v_OPERA - v_true|` and `|v_SSW - v_true|`.
    value_errors: (Scalar, Scalar),
}

/// OPERA on one pair: `None` when the bootstrap run has no member values (results
/// written before they were recorded) or the weights cannot be solved.
fn opera_pair(init: &PairResult, boot: &PairResult) -> Option<OperaPair> {
    let iv = &init.estimates.values;
    let o = opera_of(iv, &boot.estimates.values)?;
    let fqe = query_medians(&init.estimates.fqe);
    let mb = query_medians(&init.estimates.mb);
    let combined = weighted_medians(&[o.alpha.0, o.alpha.1], &[&fqe, &mb]);
    let ssw_value = iv.methods[Method::Ssw];
    Some(OperaPair {
        pair: init.name(),
        alpha: o.alpha.0,
        mae: mae(&combined, &init.truth.q),
        ssw: init.estimates.mae[Method::Ssw],
        value_errors: ((o.value - iv.truth).abs(), (ssw_value - iv.truth).abs()),
    })
}

/// Per seed both perturbations ran: OPERA on every pair both runs have.
fn per_seed(init: &SeedRuns, boot: &SeedRuns) -> Vec<(u64, Vec<OperaPair>)> {
    init.runs
        .iter()
        .filter_map(|i| {
            let b: &EnvRun = boot.runs.iter().find(|r| r.seed == i.seed)?;
            let pairs: Vec<OperaPair> = i
                .pairs
                .iter()
                .filter_map(|p| opera_pair(p, b.pair(p.behavior, p.policy)?))
                .collect();
            (!pairs.is_empty()).then_some((i.seed, pairs))
        })
        .collect()
}

fn mean(v: impl Iterator<Item = Scalar>) -> Scalar {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    s / n.max(1) as Scalar
}

/// The OPERA tables of one environment: per pair (and the mean over pairs) OPERA's
/// weight on FQE, its MAE, SSW's and SSW - OPERA, each over seeds; then the claim.
/// Empty when no seed has both runs with member values.
pub fn opera_tables(init: &SeedRuns, boot: &SeedRuns) -> Vec<Table> {
    let seeds = per_seed(init, boot);
    let Some((_, first)) = seeds.first() else {
        return Vec::new();
    };
    let mut t = Table::new(
        "comparison_opera",
        "OPERA (weights from the bootstrap run's members around the init run's medians) vs SSW, \
         MAE over seeds",
        &["pair", "OPERA weight on FQE", "OPERA", "SSW", "SSW - OPERA"],
    );
    let column = |g: &dyn Fn(&[OperaPair]) -> Option<Scalar>| -> Interval {
        let v: Vec<Scalar> = seeds.iter().filter_map(|(_, p)| g(p)).collect();
        interval(&v)
    };
    for (i, p) in first.iter().enumerate() {
        let at = |f: fn(&OperaPair) -> Scalar| {
            move |ps: &[OperaPair]| ps.iter().find(|q| q.pair == first[i].pair).map(f)
        };
        t.rows.push(vec![
            p.pair.clone(),
            column(&at(|q| q.alpha)).cell(),
            column(&at(|q| q.mae)).cell(),
            column(&at(|q| q.ssw)).cell(),
            column(&at(|q| q.ssw - q.mae)).cell(),
        ]);
    }
    let over_pairs =
        |f: fn(&OperaPair) -> Scalar| move |ps: &[OperaPair]| Some(mean(ps.iter().map(f)));
    let diff = column(&over_pairs(|q| q.ssw - q.mae));
    t.rows.push(vec![
        "mean over pairs".into(),
        column(&over_pairs(|q| q.alpha)).cell(),
        column(&over_pairs(|q| q.mae)).cell(),
        column(&over_pairs(|q| q.ssw)).cell(),
        diff.cell(),
    ]);
    let mut claim = Table::new(
        "comparison_opera_claim",
        "Claim: SSW below OPERA on mean MAE (paired over seeds), and the policy-value errors",
        &[
            "claim",
            "holds in",
            "SSW - OPERA, 95% interval",
            "verdict",
            "|v - v_true| OPERA",
            "|v - v_true| SSW",
        ],
    );
    let holds = seeds
        .iter()
        .filter(|(_, ps)| mean(ps.iter().map(|q| q.ssw - q.mae)) < 0.0)
        .count();
    let verdict = diff.verdict_below(0.0);
    claim.rows.push(vec![
        "SSW below OPERA on mean MAE".into(),
        format!("{holds} of {} seeds", seeds.len()),
        diff.cell(),
        verdict.into(),
        column(&over_pairs(|q| q.value_errors.0)).cell(),
        column(&over_pairs(|q| q.value_errors.1)).cell(),
    ]);
    vec![t, claim]
}
