//! The aggregate over seeds (docs/method.md §11): per pair and method the mean MAE with
//! its 95% interval, the paired differences SSW - AVG, SSWPR - AVG, SSW - min(FQE, MB)
//! and against the peers, each of the paper's claims as "holds in k of n seeds" beside
//! the interval on the quantity it is about and the verdict that interval gives, the
//! long per-seed table and the strip figures; last, PSSW beside SSW (the variant beyond
//! the paper, docs/method.md §9.1).

use std::fmt::Write as _;

use super::analysis::{PairEstimates, estimates, summarize};
use super::interval::{Interval, interval};
use super::results::SeedRuns;
use super::table::Table;
use super::variants::seeds_variant_table;
use crate::Scalar;
use crate::estimate::Method;
use crate::svg::{Panel, document, legend};

/// Per run (seed), every pair's estimates.
pub(super) fn per_seed(runs: &SeedRuns) -> Vec<Vec<PairEstimates>> {
    runs.runs
        .iter()
        .map(|r| r.pairs.iter().map(estimates).collect())
        .collect()
}

/// Mean over pairs of `g` of each pair.
pub(super) fn pair_mean(pairs: &[PairEstimates], g: impl Fn(&PairEstimates) -> Scalar) -> Scalar {
    pairs.iter().map(g).sum::<Scalar>() / pairs.len().max(1) as Scalar
}

/// A paired difference of two MAEs: one method's, less another's (or the lower of two
/// others').
#[derive(Clone, Copy, Debug)]
struct Difference {
    /// Its label: `SSW - AVG`, `SSW - min(FQE, MB)`.
    label: &'static str,
    of: Method,
    /// The methods subtracted (the lower of their MAEs when two).
    minus: &'static [Method],
}

impl Difference {
    fn of(&self, p: &PairEstimates) -> Scalar {
        let minus = self
            .minus
            .iter()
            .map(|&m| p.mae[m])
            .reduce(Scalar::min)
            .unwrap_or(Scalar::NAN);
        p.mae[self.of] - minus
    }
}

/// The paired differences reported per pair: SSW - AVG, SSWPR - AVG, SSW - min(FQE, MB),
/// SSW - OPERA (bootstrap runs) and SSW - BVFT's pick.
const DIFFERENCES: [Difference; 5] = [
    Difference {
        label: "SSW - AVG",
        of: Method::Ssw,
        minus: &[Method::Avg],
    },
    Difference {
        label: "SSWPR - AVG",
        of: Method::Sswpr,
        minus: &[Method::Avg],
    },
    Difference {
        label: "SSW - min(FQE, MB)",
        of: Method::Ssw,
        minus: &[Method::Fqe, Method::Mb],
    },
    Difference {
        label: "SSW - OPERA",
        of: Method::Ssw,
        minus: &[Method::Opera],
    },
    Difference {
        label: "SSW - BVFT",
        of: Method::Ssw,
        minus: &[Method::Bvft],
    },
];

/// Mean MAE per pair and method over seeds, with intervals; the last row is the mean over
/// pairs.
fn mae_table(seeds: &[Vec<PairEstimates>]) -> Table {
    let mut header = vec!["pair"];
    header.extend(Method::PAPER.map(Method::name));
    let mut t = Table::new(
        "seeds_mae",
        "MAE per pair over seeds: mean [95% interval]",
        &header,
    );
    let Some(first) = seeds.first() else {
        return t;
    };
    for (i, p) in first.iter().enumerate() {
        let mut row = vec![p.pair.clone()];
        for m in Method::PAPER {
            let v: Vec<Scalar> = seeds.iter().map(|s| s[i].mae[m]).collect();
            row.push(interval(&v).cell());
        }
        t.rows.push(row);
    }
    let mut row = vec!["mean over pairs".to_string()];
    for m in Method::PAPER {
        let v: Vec<Scalar> = seeds.iter().map(|s| pair_mean(s, |p| p.mae[m])).collect();
        row.push(interval(&v).cell());
    }
    t.rows.push(row);
    t
}

/// The paired differences per pair over seeds (negative: the combination errs less).
fn difference_table(seeds: &[Vec<PairEstimates>]) -> Table {
    let mut header = vec!["pair"];
    header.extend(DIFFERENCES.map(|d| d.label));
    let mut t = Table::new(
        "seeds_differences",
        "Paired differences of MAE over seeds: mean [95% interval] (below 0: the combination errs less)",
        &header,
    );
    let Some(first) = seeds.first() else {
        return t;
    };
    for (i, p) in first.iter().enumerate() {
        let mut row = vec![p.pair.clone()];
        for d in &DIFFERENCES {
            let v: Vec<Scalar> = seeds.iter().map(|s| d.of(&s[i])).collect();
            row.push(interval(&v).cell());
        }
        t.rows.push(row);
    }
    let mut row = vec!["mean over pairs".to_string()];
    for d in &DIFFERENCES {
        let v: Vec<Scalar> = seeds.iter().map(|s| pair_mean(s, |p| d.of(p))).collect();
        row.push(interval(&v).cell());
    }
    t.rows.push(row);
    t
}

/// Per seed, the quantities behind the claims (seeds without one left out, a peer's
/// difference NaN where the run has no such peer).
struct ClaimQuantities {
    ssw_avg: Vec<Scalar>,
    sswpr_avg: Vec<Scalar>,
    ssw_worst: Vec<Scalar>,
    sswpr_worst: Vec<Scalar>,
    ssw_beats: Vec<Scalar>,
    sswpr_beats: Vec<Scalar>,
    ssw_opera: Vec<Scalar>,
    ssw_bvft: Vec<Scalar>,
}

impl ClaimQuantities {
    fn new(seeds: &[Vec<PairEstimates>]) -> Self {
        let summaries: Vec<_> = seeds.iter().map(|s| summarize(s)).collect();
        let col = |g: &dyn Fn(usize) -> Option<Scalar>| -> Vec<Scalar> {
            (0..seeds.len()).filter_map(g).collect()
        };
        let mean_mae = |i: usize, m: Method| summaries[i].get(m).map(|s| s.mean_mae);
        let minus = |a: Method, b: Method| col(&|i| Some(mean_mae(i, a)? - mean_mae(i, b)?));
        let worst = |m: Method| col(&|i| summaries[i].get(m).map(|s| s.worst as Scalar));
        let beats = |m: Method| {
            col(&|i| {
                summaries[i]
                    .get(m)
                    .and_then(|s| s.beats_both)
                    .map(|b| b as Scalar)
            })
        };
        ClaimQuantities {
            ssw_avg: minus(Method::Ssw, Method::Avg),
            sswpr_avg: minus(Method::Sswpr, Method::Avg),
            ssw_worst: worst(Method::Ssw),
            sswpr_worst: worst(Method::Sswpr),
            ssw_beats: beats(Method::Ssw),
            sswpr_beats: beats(Method::Sswpr),
            ssw_opera: minus(Method::Ssw, Method::Opera),
            ssw_bvft: minus(Method::Ssw, Method::Bvft),
        }
    }
}

/// Seeds where both `a` and `b` satisfy `ok`.
fn both(a: &[Scalar], b: &[Scalar], ok: impl Fn(Scalar) -> bool) -> usize {
    a.iter().zip(b).filter(|(x, y)| ok(**x) && ok(**y)).count()
}

/// "Never the worst": holds only if no seed has a worst pair; does not hold if the
/// interval on the count lies above 0.
fn never_verdict(v: &[Scalar]) -> &'static str {
    let i = interval(v);
    if i.n > 0 && v.iter().all(|&x| x == 0.0) {
        "holds"
    } else if i.lo > 0.0 {
        "does not hold"
    } else {
        "undecided"
    }
}

/// "In at least half the pairs": the interval on the count against `half`.
fn half_verdict(v: &[Scalar], half: Scalar) -> &'static str {
    let i = interval(v);
    if i.lo >= half {
        "holds"
    } else if i.hi < half {
        "does not hold"
    } else {
        "undecided"
    }
}

/// `k of n seeds`.
fn holds(k: usize, of: usize) -> String {
    format!("{k} of {of} seeds")
}

/// Seeds where a difference is below 0, of those that have it (not NaN).
fn below_count(v: &[Scalar]) -> String {
    holds(
        v.iter().filter(|&&x| x < 0.0).count(),
        v.iter().filter(|x| !x.is_nan()).count(),
    )
}

/// One row of the claims table: claim (empty on its second row), "k of n seeds", the
/// quantity, its per-seed values and the verdict on them.
type ClaimRow<'a> = (
    &'static str,
    String,
    &'static str,
    &'a [Scalar],
    &'static str,
);

/// The paper's three claims, each on two rows (SSW's quantity, then SSWPR's).
fn paper_claim_rows(q: &ClaimQuantities, n: usize, half: Scalar) -> Vec<ClaimRow<'_>> {
    let below_zero = |v: &[Scalar]| interval(v).verdict_below(0.0);
    let (avg, pr_avg) = (&q.ssw_avg[..], &q.sswpr_avg[..]);
    let (worst, pr_worst) = (&q.ssw_worst[..], &q.sswpr_worst[..]);
    let (beats, pr_beats) = (&q.ssw_beats[..], &q.sswpr_beats[..]);
    vec![
        (
            "SSW and SSWPR below AVG on mean MAE",
            holds(both(avg, pr_avg, |x| x < 0.0), n),
            "SSW - AVG mean MAE",
            avg,
            below_zero(avg),
        ),
        (
            "",
            String::new(),
            "SSWPR - AVG mean MAE",
            pr_avg,
            below_zero(pr_avg),
        ),
        (
            "SSW and SSWPR never the worst",
            holds(both(worst, pr_worst, |x| x == 0.0), n),
            "pairs where SSW is worst",
            worst,
            never_verdict(worst),
        ),
        (
            "",
            String::new(),
            "pairs where SSWPR is worst",
            pr_worst,
            never_verdict(pr_worst),
        ),
        (
            "SSW and SSWPR beat both FQE and MB in at least half the pairs",
            holds(both(beats, pr_beats, |x| x >= half), n),
            "pairs where SSW beats both",
            beats,
            half_verdict(beats, half),
        ),
        (
            "",
            String::new(),
            "pairs where SSWPR beats both",
            pr_beats,
            half_verdict(pr_beats, half),
        ),
    ]
}

/// The paper's three claims, "SSW below OPERA" and "SSW below BVFT's pick" per seed
/// ("holds in k of n seeds"), beside the interval on the mean of the quantity behind each
/// and the verdict that interval gives: `holds` if it lies wholly on the claim's side,
/// `does not hold` if wholly on the other, else `undecided`.
fn claims_table(seeds: &[Vec<PairEstimates>]) -> Table {
    let mut t = Table::new(
        "seeds_claims",
        "The paper's claims over seeds: seeds where each holds, the interval on the mean behind it and its verdict",
        &[
            "claim",
            "holds in",
            "quantity",
            "mean [95% interval]",
            "verdict",
        ],
    );
    let half = seeds.first().map_or(0, Vec::len) as Scalar / 2.0;
    let q = ClaimQuantities::new(seeds);
    let mut rows = paper_claim_rows(&q, seeds.len(), half);
    for (claim, quantity, v) in [
        (
            "SSW below OPERA on mean MAE",
            "SSW - OPERA mean MAE",
            &q.ssw_opera,
        ),
        (
            "SSW below BVFT's pick on mean MAE",
            "SSW - BVFT mean MAE",
            &q.ssw_bvft,
        ),
    ] {
        rows.push((
            claim,
            below_count(v),
            quantity,
            v,
            interval(v).verdict_below(0.0),
        ));
    }
    for (claim, k, quantity, values, verdict) in rows {
        let i = interval(values);
        // A quantity no run computed (OPERA without bootstrap members) has no verdict.
        let verdict = if i.n == 0 { "-" } else { verdict };
        t.rows.push(vec![
            claim.to_string(),
            k,
            quantity.to_string(),
            i.cell(),
            verdict.to_string(),
        ]);
    }
    t
}

/// The aggregate tables of one environment (empty without runs).
pub fn aggregate_tables(runs: &SeedRuns) -> Vec<Table> {
    let seeds = per_seed(runs);
    vec![
        mae_table(&seeds),
        difference_table(&seeds),
        claims_table(&seeds),
        seeds_variant_table(runs),
    ]
}

/// Every seed's MAE per pair and method, in long form: `seed,pair,method,mae`.
pub fn per_seed_csv(runs: &SeedRuns) -> String {
    let mut out = String::new();
    for (run, pairs) in runs.runs.iter().zip(per_seed(runs)) {
        for p in &pairs {
            for (m, mae) in p.mae.iter() {
                let _ = writeln!(out, "{},{},{},{},{mae}", runs.env, run.seed, p.pair, m);
            }
        }
    }
    out
}

/// The per-seed mean MAE over pairs of each competing method as strips, one point per
/// seed, with the mean and its interval.
pub fn strip_figure(runs: &SeedRuns) -> String {
    let seeds = per_seed(runs);
    let columns: Vec<(&str, Vec<Scalar>)> = Method::COMPETING
        .into_iter()
        .map(|m| {
            let v = seeds.iter().map(|s| pair_mean(s, |p| p.mae[m])).collect();
            (m.name(), v)
        })
        .collect();
    strips(
        &columns,
        (
            &format!("{} seeds; bars: mean and 95% interval", seeds.len()),
            "mean MAE over the 8 pairs",
        ),
        &format!("{}: mean MAE per seed and method", runs.env),
    )
}

/// The per-seed paired differences of mean MAE over pairs (SSW - AVG, SSWPR - AVG,
/// SSW - OPERA, SSW - BVFT; those the runs have) as strips with the mean, its interval
/// and the zero line: below zero, the first method errs less. An init run has SSW - OPERA
/// once it has borrowed OPERA from the bootstrap run of its seed
/// ([`super::peers::lend_opera`]).
pub fn difference_figure(runs: &SeedRuns) -> String {
    let seeds = per_seed(runs);
    // The differences against one method each (not SSW - min(FQE, MB)).
    let columns: Vec<(&str, Vec<Scalar>)> = DIFFERENCES
        .iter()
        .filter(|d| d.minus.len() == 1)
        .map(|d| {
            let v: Vec<Scalar> = seeds.iter().map(|s| pair_mean(s, |p| d.of(p))).collect();
            (d.label, v)
        })
        .filter(|(_, v)| v.iter().any(|x| !x.is_nan()))
        .collect();
    strips(
        &columns,
        (
            &format!(
                "{} seeds; bars: mean and 95% interval; below 0: the first errs less",
                seeds.len()
            ),
            "difference of mean MAE over the 8 pairs",
        ),
        &format!("{}: paired differences per seed", runs.env),
    )
}

/// Strips of per-seed values, one column each, with each column's mean and interval
/// (NaN values left out) and a line at zero when the range crosses it.
fn strips(
    columns: &[(&str, Vec<Scalar>)],
    (subtitle, ylabel): (&str, &str),
    title: &str,
) -> String {
    const COLORS: [&str; 5] = ["#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00"];
    let intervals: Vec<Interval> = columns.iter().map(|(_, v)| interval(v)).collect();
    let values = columns
        .iter()
        .flat_map(|(_, v)| v.iter().copied())
        .chain(intervals.iter().flat_map(|i| [i.lo, i.hi]))
        .filter(|v| v.is_finite());
    let (lo, hi) = values.fold((Scalar::INFINITY, Scalar::NEG_INFINITY), |(l, h), v| {
        (l.min(v), h.max(v))
    });
    let (lo, hi) = if lo.is_finite() {
        let pad = 0.08 * (hi.max(0.0) - lo.min(0.0)) + 1e-9;
        (
            0.0_f64.min(lo - pad * Scalar::from(lo < 0.0)),
            hi.max(0.0) + pad,
        )
    } else {
        (0.0, 1.0)
    };
    let panel = Panel {
        x: 80.0,
        y: 50.0,
        w: 460.0,
        h: 360.0,
        xr: (-0.5, columns.len().max(1) as Scalar - 0.5),
        yr: (lo, hi),
    };
    let mut body = String::new();
    let labels: Vec<&str> = columns.iter().map(|(l, _)| *l).collect();
    panel.category_axes(&mut body, subtitle, &labels, ylabel);
    if lo < 0.0 {
        let right = columns.len() as Scalar - 0.5;
        panel.polyline(&mut body, &[(-0.5, 0.0), (right, 0.0)], "#777", true);
    }
    for (m, ((_, vals), iv)) in columns.iter().zip(&intervals).enumerate() {
        let n = vals.len().max(1) as Scalar;
        let pts: Vec<(Scalar, Scalar)> = vals
            .iter()
            .enumerate()
            .filter(|(_, v)| v.is_finite())
            .map(|(i, &v)| (m as Scalar - 0.2 + 0.4 * (i as Scalar + 0.5) / n, v))
            .collect();
        panel.points(&mut body, &pts, COLORS[m % COLORS.len()]);
        let x = m as Scalar;
        if iv.mean.is_finite() {
            panel.polyline(
                &mut body,
                &[(x - 0.3, iv.mean), (x + 0.3, iv.mean)],
                "#000",
                false,
            );
        }
        if iv.lo.is_finite() {
            panel.polyline(
                &mut body,
                &[(x + 0.25, iv.lo), (x + 0.25, iv.hi)],
                "#000",
                false,
            );
        }
    }
    legend(
        &mut body,
        560.0,
        70.0,
        &[
            ("one seed".to_string(), "#555", false),
            ("mean, 95% interval".to_string(), "#000", true),
        ],
    );
    document(760.0, 460.0, title, &body)
}
