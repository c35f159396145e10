//! Results over several master seeds (docs/method.md §11): which runs a shard does, 95%
//! intervals on means over seeds, and the aggregate tables: per pair and method the mean
//! MAE with its interval, the paired differences SSW - AVG, SSWPR - AVG and
//! SSW - min(FQE, MB), and each of the paper's claims as "holds in k of n seeds" beside
//! the interval on the quantity it is about.
//!
//! A run of many seeds is split into work units, one per (seed, environment); shard `k`
//! of `n` does the units whose position in seed-major order is `k` modulo `n`, so every
//! unit is done by exactly one shard and no two shards share an artifact.

use std::fmt::Write as _;

use super::analysis::{
    Agreement, COMPETING, METHODS, PairEstimates, agreement, estimates, method_index, summarize,
};
use super::pipeline::EnvRun;
use super::report::Table;
use super::svg::{Panel, document, legend};
use crate::env::EnvId;
use crate::{Error, Result, Scalar};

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

/// The 0.975 quantile of Student's t with `df` degrees of freedom (the half-width factor
/// of a two-sided 95% interval), by bisection on the distribution function.
pub fn t_975(df: usize) -> Scalar {
    let df = df.max(1) as Scalar;
    let (mut lo, mut hi) = (0.0, 1000.0);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if t_cdf(mid, df) < 0.975 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// Student's t distribution function at `t >= 0`: `1 - I_x(df/2, 1/2) / 2` with
/// `x = df / (df + t^2)`.
fn t_cdf(t: Scalar, df: Scalar) -> Scalar {
    1.0 - 0.5 * incomplete_beta(df / (df + t * t), 0.5 * df, 0.5)
}

/// The regularized incomplete beta function `I_x(a, b)` (continued fraction, Lentz).
fn incomplete_beta(x: Scalar, a: Scalar, b: Scalar) -> Scalar {
    if x <= 0.0 {
        return 0.0;
    }
    if x >= 1.0 {
        return 1.0;
    }
    let ln_front = ln_gamma(a + b) - ln_gamma(a) - ln_gamma(b) + a * x.ln() + b * (1.0 - x).ln();
    if x > (a + 1.0) / (a + b + 2.0) {
        return 1.0 - incomplete_beta(1.0 - x, b, a);
    }
    let tiny = 1e-300;
    let (mut c, mut d) = (1.0, 1.0 - (a + b) * x / (a + 1.0));
    d = 1.0 / if d.abs() < tiny { tiny } else { d };
    let mut f = d;
    for m in 1..300 {
        let m = m as Scalar;
        for num in [
            m * (b - m) * x / ((a + 2.0 * m - 1.0) * (a + 2.0 * m)),
            -(a + m) * (a + b + m) * x / ((a + 2.0 * m) * (a + 2.0 * m + 1.0)),
        ] {
            d = 1.0 + num * d;
            d = 1.0 / if d.abs() < tiny { tiny } else { d };
            c = 1.0 + num / c;
            c = if c.abs() < tiny { tiny } else { c };
            f *= c * d;
        }
        if (c * d - 1.0).abs() < 1e-15 {
            break;
        }
    }
    ln_front.exp() * f / a
}

/// `ln Gamma(x)` for `x > 0` (Lanczos, g = 7, 9 terms).
fn ln_gamma(x: Scalar) -> Scalar {
    const G: [Scalar; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        let pi = std::f64::consts::PI;
        return (pi / (pi * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = G[0];
    let t = x + 7.5;
    for (i, g) in G.iter().enumerate().skip(1) {
        a += g / (x + i as Scalar);
    }
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// A mean over seeds with its two-sided 95% Student-t interval (`n - 1` degrees of
/// freedom); the bounds are NaN for fewer than two seeds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Interval {
    /// Seeds.
    pub n: usize,
    /// The mean.
    pub mean: Scalar,
    /// Lower bound.
    pub lo: Scalar,
    /// Upper bound.
    pub hi: Scalar,
}

/// The mean of `values` with its interval. NaN values (a quantity a run did not
/// compute, such as BVFT's pick in results from before it) are left out.
pub fn interval(values: &[Scalar]) -> Interval {
    let values: Vec<Scalar> = values.iter().copied().filter(|v| !v.is_nan()).collect();
    let n = values.len();
    let mean = values.iter().sum::<Scalar>() / n.max(1) as Scalar;
    if n < 2 {
        return Interval {
            n,
            mean: if n == 0 { Scalar::NAN } else { mean },
            lo: Scalar::NAN,
            hi: Scalar::NAN,
        };
    }
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<Scalar>() / (n - 1) as Scalar;
    let half = t_975(n - 1) * (var / n as Scalar).sqrt();
    Interval {
        n,
        mean,
        lo: mean - half,
        hi: mean + half,
    }
}

impl Interval {
    /// The verdict on "the mean lies below `threshold`": `holds` if the whole interval
    /// does, `does not hold` if the whole interval lies above, else `undecided` (also
    /// with fewer than two values, which have no interval).
    pub fn verdict_below(&self, threshold: Scalar) -> &'static str {
        if self.hi < threshold {
            "holds"
        } else if self.lo > threshold {
            "does not hold"
        } else {
            "undecided"
        }
    }

    /// `mean [lo, hi]` to three decimals (`mean` alone for one seed, `-` for none).
    pub fn cell(&self) -> String {
        if self.n == 0 {
            "-".to_string()
        } else if self.lo.is_nan() {
            format!("{:.3}", self.mean)
        } else {
            format!("{:.3} [{:.3}, {:.3}]", self.mean, self.lo, self.hi)
        }
    }
}

/// One environment's complete runs, one per seed (in seed order).
#[derive(Clone, Debug)]
pub struct SeedRuns {
    /// The environment.
    pub env: EnvId,
    /// The runs.
    pub runs: Vec<EnvRun>,
}

/// Per run (seed), every pair's estimates.
fn per_seed(runs: &SeedRuns) -> Vec<Vec<PairEstimates>> {
    runs.runs
        .iter()
        .map(|r| r.pairs.iter().map(estimates).collect())
        .collect()
}

/// Mean over pairs of `g` of each pair.
fn pair_mean(pairs: &[PairEstimates], g: impl Fn(&PairEstimates) -> Scalar) -> Scalar {
    pairs.iter().map(g).sum::<Scalar>() / pairs.len().max(1) as Scalar
}

/// The paired differences reported per pair: SSW - AVG, SSWPR - AVG, SSW - min(FQE, MB),
/// SSW - OPERA (bootstrap runs) and SSW - BVFT's pick.
const DIFFERENCES: [&str; 5] = [
    "SSW - AVG",
    "SSWPR - AVG",
    "SSW - min(FQE, MB)",
    "SSW - OPERA",
    "SSW - BVFT",
];

fn difference(p: &PairEstimates, which: usize) -> Scalar {
    let m = |n: &str| p.mae[method_index(n)];
    match which {
        0 => m("SSW") - m("AVG"),
        1 => m("SSWPR") - m("AVG"),
        2 => m("SSW") - m("FQE").min(m("MB")),
        3 => m("SSW") - m("OPERA"),
        _ => m("SSW") - m("BVFT"),
    }
}

/// Mean MAE per pair and method over seeds, with intervals; the last row is the mean over
/// pairs.
fn mae_table(seeds: &[Vec<PairEstimates>]) -> Table {
    let mut header = vec!["pair"];
    header.extend(METHODS);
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
        for m in 0..METHODS.len() {
            let v: Vec<Scalar> = seeds.iter().map(|s| s[i].mae[m]).collect();
            row.push(interval(&v).cell());
        }
        t.rows.push(row);
    }
    let mut row = vec!["mean over pairs".to_string()];
    for m in 0..METHODS.len() {
        let v: Vec<Scalar> = seeds.iter().map(|s| pair_mean(s, |p| p.mae[m])).collect();
        row.push(interval(&v).cell());
    }
    t.rows.push(row);
    t
}

/// The paired differences per pair over seeds (negative: the combination errs less).
fn difference_table(seeds: &[Vec<PairEstimates>]) -> Table {
    let mut header = vec!["pair"];
    header.extend(DIFFERENCES);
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
        for d in 0..DIFFERENCES.len() {
            let v: Vec<Scalar> = seeds.iter().map(|s| difference(&s[i], d)).collect();
            row.push(interval(&v).cell());
        }
        t.rows.push(row);
    }
    let mut row = vec!["mean over pairs".to_string()];
    for d in 0..DIFFERENCES.len() {
        let v: Vec<Scalar> = seeds
            .iter()
            .map(|s| pair_mean(s, |p| difference(p, d)))
            .collect();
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
        let by = |i: usize, name: &str| summaries[i].iter().find(|s| s.method == name).cloned();
        let col = |g: &dyn Fn(usize) -> Option<Scalar>| -> Vec<Scalar> {
            (0..seeds.len()).filter_map(g).collect()
        };
        let mean_mae = |i: usize, m: &str| by(i, m).map(|s| s.mean_mae);
        let minus = |a: &str, b: &str| col(&|i| Some(mean_mae(i, a)? - mean_mae(i, b)?));
        let worst = |m: &str| col(&|i| by(i, m).map(|s| s.worst as Scalar));
        let beats = |m: &str| col(&|i| by(i, m).and_then(|s| s.beats_both).map(|b| b as Scalar));
        ClaimQuantities {
            ssw_avg: minus("SSW", "AVG"),
            sswpr_avg: minus("SSWPR", "AVG"),
            ssw_worst: worst("SSW"),
            sswpr_worst: worst("SSWPR"),
            ssw_beats: beats("SSW"),
            sswpr_beats: beats("SSWPR"),
            ssw_opera: minus("SSW", "OPERA"),
            ssw_bvft: minus("SSW", "BVFT"),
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
    ]
}

/// Every seed's MAE per pair and method, in long form: `seed,pair,method,mae`.
pub fn per_seed_csv(runs: &SeedRuns) -> String {
    let mut out = String::new();
    for (run, pairs) in runs.runs.iter().zip(per_seed(runs)) {
        for p in &pairs {
            for (m, mae) in METHODS.iter().zip(&p.mae) {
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
    let columns: Vec<(&str, Vec<Scalar>)> = (0..COMPETING)
        .map(|m| {
            let v = seeds.iter().map(|s| pair_mean(s, |p| p.mae[m])).collect();
            (METHODS[m], v)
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
    let columns: Vec<(&str, Vec<Scalar>)> = [0, 1, 3, 4]
        .into_iter()
        .map(|d| {
            let v: Vec<Scalar> = seeds
                .iter()
                .map(|s| pair_mean(s, |p| difference(p, d)))
                .collect();
            (DIFFERENCES[d], v)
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
        for (k, name) in METHODS[..COMPETING].iter().enumerate() {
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
                .push(vec![pair, name.to_string(), of(is).cell(), of(bs).cell()]);
        }
    }
    m
}

/// SSW / AVG of the mean MAE over pairs, init vs bootstrap.
fn ratio_comparison(is: &[Vec<PairEstimates>], bs: &[Vec<PairEstimates>]) -> Table {
    let ratio = |seeds: &[Vec<PairEstimates>]| {
        let v: Vec<Scalar> = seeds
            .iter()
            .map(|s| {
                pair_mean(s, |p| p.mae[method_index("SSW")])
                    / pair_mean(s, |p| p.mae[method_index("AVG")])
            })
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

    /// Student-t quantiles against published values (scipy.stats.t.ppf(0.975, df)).
    #[test]
    fn t_quantiles_match_tables() {
        for (df, want) in [
            (1, 12.706_204_736),
            (2, 4.302_652_730),
            (4, 2.776_445_105),
            (9, 2.262_157_163),
            (29, 2.045_229_642),
            (1000, 1.962_339_081),
        ] {
            let t = t_975(df);
            assert!((t - want).abs() < 1e-6, "df {df}: {t} vs {want}");
        }
    }

    /// Mean 2, sample sd 1 over 3 values: half-width t(2) / sqrt(3).
    #[test]
    fn intervals_by_hand() {
        let i = interval(&[1.0, 2.0, 3.0]);
        let half = 4.302_652_730 / 3.0_f64.sqrt();
        assert!((i.mean - 2.0).abs() < 1e-12);
        assert!((i.hi - 2.0 - half).abs() < 1e-6 && (2.0 - i.lo - half).abs() < 1e-6);
        let one = interval(&[5.0]);
        assert_eq!(one.mean, 5.0);
        assert!(one.lo.is_nan() && one.cell() == "5.000");
    }
}
