//! Tables of the evaluation protocol (SPEC 11) from per-pair results: per-pair errors
//! (paper Tables 1, 9), summaries (Tables 2, 3), data statistics (Table 4), partition
//! errors (Tables 5, 6), stability-error agreement (Table 7) and diagnostics, rendered
//! as Markdown and CSV.

use std::fmt::Write as _;

use serde::{Deserialize, Serialize};

use super::pipeline::{EnvRun, PairResult, mae, medians};
use crate::Scalar;
use crate::ope::StopReason;

/// The estimates compared, in table order.
pub const METHODS: [&str; 6] = ["FQE", "MB", "AVG", "SSW", "ORACLE", "PICK"];
/// The estimates that compete (the skylines are excluded from best / worst counts).
const COMPETING: usize = 4;

/// Per-tuple estimates of every method for one pair.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PairEstimates {
    /// `behavior/policy`.
    pub pair: String,
    /// Estimates per method (in [`METHODS`] order), per tuple.
    pub estimates: Vec<Vec<Scalar>>,
    /// Mean absolute error per method.
    pub mae: Vec<Scalar>,
}

/// Every method's estimates for one pair (ORACLE per tuple, PICK per pair).
pub fn estimates(p: &PairResult) -> PairEstimates {
    let n = p.truth.len();
    let fqe = medians(&p.fqe);
    let mb = medians(&p.mb);
    let avg: Vec<Scalar> = fqe.iter().zip(&mb).map(|(a, b)| 0.5 * (a + b)).collect();
    let oracle: Vec<Scalar> = (0..n)
        .map(|i| {
            if (fqe[i] - p.truth[i]).abs() <= (mb[i] - p.truth[i]).abs() {
                fqe[i]
            } else {
                mb[i]
            }
        })
        .collect();
    let pick = if mae(&fqe, &p.truth) <= mae(&mb, &p.truth) {
        fqe.clone()
    } else {
        mb.clone()
    };
    let estimates = vec![fqe, mb, avg, p.ssw.clone(), oracle, pick];
    let mae = estimates.iter().map(|e| mae(e, &p.truth)).collect();
    PairEstimates {
        pair: format!("{}/{}", p.behavior, p.policy),
        estimates,
        mae,
    }
}

/// Table 2/3 row of one method over an environment's pairs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Method name.
    pub method: String,
    /// Mean MAE over pairs.
    pub mean_mae: Scalar,
    /// Pairs where it has the lowest MAE among FQE, MB, AVG, SSW.
    pub best: usize,
    /// Pairs where it has the highest.
    pub worst: usize,
    /// Pairs where it beats both FQE and MB (for the combinations).
    pub beats_both: Option<usize>,
}

/// Summaries of every method over the pairs of one environment.
pub fn summarize(pairs: &[PairEstimates]) -> Vec<Summary> {
    METHODS
        .iter()
        .enumerate()
        .map(|(m, name)| {
            let mean_mae =
                pairs.iter().map(|p| p.mae[m]).sum::<Scalar>() / pairs.len().max(1) as Scalar;
            let rank = |p: &PairEstimates, better: bool| {
                let target = p.mae[..COMPETING].iter().copied().fold(
                    if better {
                        Scalar::INFINITY
                    } else {
                        Scalar::NEG_INFINITY
                    },
                    |a, b| {
                        if better { a.min(b) } else { a.max(b) }
                    },
                );
                m < COMPETING && p.mae[m] == target
            };
            Summary {
                method: name.to_string(),
                mean_mae,
                best: pairs.iter().filter(|p| rank(p, true)).count(),
                worst: pairs.iter().filter(|p| rank(p, false)).count(),
                beats_both: (2..COMPETING).contains(&m).then(|| {
                    pairs
                        .iter()
                        .filter(|p| p.mae[m] < p.mae[0].min(p.mae[1]))
                        .count()
                }),
            }
        })
        .collect()
}

/// Errors of each method on the tuples where FQE errs less (partition A) and where MB
/// does (B), and the share of tuples in A (Tables 5, 6).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Partitions {
    /// `behavior/policy`.
    pub pair: String,
    /// Share of tuples in partition A.
    pub share_a: Scalar,
    /// MAE per competing method on A.
    pub mae_a: Vec<Scalar>,
    /// MAE per competing method on B.
    pub mae_b: Vec<Scalar>,
}

/// Partition errors of one pair.
pub fn partitions(p: &PairResult, e: &PairEstimates) -> Partitions {
    let n = p.truth.len();
    let in_a: Vec<bool> = (0..n)
        .map(|i| (e.estimates[0][i] - p.truth[i]).abs() <= (e.estimates[1][i] - p.truth[i]).abs())
        .collect();
    let part = |want: bool| -> Vec<Scalar> {
        (0..COMPETING)
            .map(|m| {
                let errs: Vec<Scalar> = (0..n)
                    .filter(|&i| in_a[i] == want)
                    .map(|i| (e.estimates[m][i] - p.truth[i]).abs())
                    .collect();
                if errs.is_empty() {
                    Scalar::NAN
                } else {
                    errs.iter().sum::<Scalar>() / errs.len() as Scalar
                }
            })
            .collect()
    };
    Partitions {
        pair: e.pair.clone(),
        share_a: in_a.iter().filter(|&&a| a).count() as Scalar / n.max(1) as Scalar,
        mae_a: part(true),
        mae_b: part(false),
    }
}

/// Table 7: how often the less stable method (larger `u`) has the larger error, over
/// tuples whose two `u` differ; and the share of tuples left out because they tie.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Agreement {
    /// `behavior/policy`.
    pub pair: String,
    /// Share of untied tuples where the larger `u` goes with the larger error.
    pub agreement: Scalar,
    /// Share of tuples with equal `u` (left out).
    pub tied: Scalar,
    /// Share of tuples with `u` saturated at 0 / 1, for FQE and MB.
    pub saturated: [[Scalar; 2]; 2],
}

/// Stability-error agreement of one pair.
pub fn agreement(p: &PairResult, e: &PairEstimates) -> Agreement {
    let n = p.truth.len();
    let (mut agree, mut untied) = (0usize, 0usize);
    for i in 0..n {
        if p.u_fqe[i] == p.u_mb[i] {
            continue;
        }
        untied += 1;
        let fqe_err = (e.estimates[0][i] - p.truth[i]).abs();
        let mb_err = (e.estimates[1][i] - p.truth[i]).abs();
        if (p.u_fqe[i] > p.u_mb[i]) == (fqe_err > mb_err) {
            agree += 1;
        }
    }
    let share = |u: &[Scalar], v: Scalar| {
        u.iter().filter(|&&x| x == v).count() as Scalar / n.max(1) as Scalar
    };
    Agreement {
        pair: e.pair.clone(),
        agreement: if untied == 0 {
            Scalar::NAN
        } else {
            agree as Scalar / untied as Scalar
        },
        tied: (n - untied) as Scalar / n.max(1) as Scalar,
        saturated: [
            [share(&p.u_fqe, 0.0), share(&p.u_fqe, 1.0)],
            [share(&p.u_mb, 0.0), share(&p.u_mb, 1.0)],
        ],
    }
}

/// Spearman rank correlation (average ranks for ties); NaN when either side is constant.
pub fn spearman(a: &[Scalar], b: &[Scalar]) -> Scalar {
    fn ranks(v: &[Scalar]) -> Vec<Scalar> {
        let mut idx: Vec<usize> = (0..v.len()).collect();
        idx.sort_by(|&i, &j| v[i].total_cmp(&v[j]));
        let mut r = vec![0.0; v.len()];
        let mut i = 0;
        while i < idx.len() {
            let mut j = i;
            while j + 1 < idx.len() && v[idx[j + 1]] == v[idx[i]] {
                j += 1;
            }
            for &k in &idx[i..=j] {
                r[k] = (i + j) as Scalar / 2.0 + 1.0;
            }
            i = j + 1;
        }
        r
    }
    let (ra, rb) = (ranks(a), ranks(b));
    let n = ra.len() as Scalar;
    let (ma, mb) = (ra.iter().sum::<Scalar>() / n, rb.iter().sum::<Scalar>() / n);
    let cov: Scalar = ra.iter().zip(&rb).map(|(x, y)| (x - ma) * (y - mb)).sum();
    let va: Scalar = ra.iter().map(|x| (x - ma).powi(2)).sum();
    let vb: Scalar = rb.iter().map(|y| (y - mb).powi(2)).sum();
    if va == 0.0 || vb == 0.0 {
        Scalar::NAN
    } else {
        cov / (va * vb).sqrt()
    }
}

fn f(v: Scalar) -> String {
    if v.is_nan() {
        "-".into()
    } else {
        format!("{v:.3}")
    }
}

/// The Markdown report of one or more environments' runs.
pub fn markdown(runs: &[EnvRun]) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "# SSW reproduction report\n");
    let _ = writeln!(
        out,
        "Not yet in this report: SSWPR, the ablations (c, k, FQE without its stopping rule) and \
         the figures. Every number below is computed by this run.\n"
    );
    for run in runs {
        let est: Vec<PairEstimates> = run.pairs.iter().map(estimates).collect();
        let _ = writeln!(
            out,
            "## {} (preset {:?}, seed {}, {} members)\n",
            run.env, run.config.preset, run.seed, run.config.members
        );
        let _ = writeln!(out, "### MAE per pair (Tables 1, 9)\n");
        let _ = writeln!(out, "| pair | {} |", METHODS.join(" | "));
        let _ = writeln!(out, "|---|{}", "---|".repeat(METHODS.len()));
        for e in &est {
            let _ = writeln!(
                out,
                "| {} | {} |",
                e.pair,
                e.mae.iter().map(|&v| f(v)).collect::<Vec<_>>().join(" | ")
            );
        }
        let _ = writeln!(out, "\n### Summary (Tables 2, 3)\n");
        let _ = writeln!(
            out,
            "| method | mean MAE | # best | # worst | # beats both |\n|---|---|---|---|---|"
        );
        for s in summarize(&est) {
            let (best, worst) = if METHODS[..COMPETING].contains(&s.method.as_str()) {
                (s.best.to_string(), s.worst.to_string())
            } else {
                ("-".into(), "-".into())
            };
            let both = s.beats_both.map_or("-".into(), |b| b.to_string());
            let _ = writeln!(
                out,
                "| {} | {} | {best} | {worst} | {both} |",
                s.method,
                f(s.mean_mae)
            );
        }
        let _ = writeln!(
            out,
            "\n### Partitions (Tables 5, 6): A = tuples where FQE errs less\n"
        );
        let _ = writeln!(
            out,
            "| pair | share A | FQE A | MB A | AVG A | SSW A | FQE B | MB B | AVG B | SSW B |\n|---|---|---|---|---|---|---|---|---|---|"
        );
        for (p, e) in run.pairs.iter().zip(&est) {
            let q = partitions(p, e);
            let cells: Vec<String> = q.mae_a.iter().chain(&q.mae_b).map(|&v| f(v)).collect();
            let _ = writeln!(
                out,
                "| {} | {} | {} |",
                q.pair,
                f(q.share_a),
                cells.join(" | ")
            );
        }
        let _ = writeln!(
            out,
            "\n### Stability-error agreement (Table 7) and saturation\n"
        );
        let _ = writeln!(
            out,
            "| pair | agreement | tied (left out) | FQE u=0 | FQE u=1 | MB u=0 | MB u=1 |\n|---|---|---|---|---|---|---|"
        );
        for (p, e) in run.pairs.iter().zip(&est) {
            let a = agreement(p, e);
            let _ = writeln!(
                out,
                "| {} | {} | {} | {} | {} | {} | {} |",
                a.pair,
                f(a.agreement),
                f(a.tied),
                f(a.saturated[0][0]),
                f(a.saturated[0][1]),
                f(a.saturated[1][0]),
                f(a.saturated[1][1])
            );
        }
        let _ = writeln!(
            out,
            "\n### Policy values v(pi_e) over reset states (beyond the paper)\n"
        );
        let _ = writeln!(
            out,
            "| pair | true | FQE | MB | AVG | SSW |\n|---|---|---|---|---|---|"
        );
        for p in &run.pairs {
            let v = &p.values;
            let _ = writeln!(
                out,
                "| {}/{} | {} | {} | {} | {} | {} |",
                p.behavior,
                p.policy,
                f(v.truth),
                f(v.fqe),
                f(v.mb),
                f(v.avg),
                f(v.ssw)
            );
        }
        let _ = writeln!(
            out,
            "\nRank correlation (Spearman) of each data set's four estimated values with the true ones:\n"
        );
        let _ = writeln!(
            out,
            "| data | FQE | MB | AVG | SSW |\n|---|---|---|---|---|"
        );
        for b in ["b1", "b2"] {
            let ps: Vec<_> = run.pairs.iter().filter(|p| p.behavior == b).collect();
            let truth: Vec<Scalar> = ps.iter().map(|p| p.values.truth).collect();
            let col = |g: &dyn Fn(&super::pipeline::PolicyValues) -> Scalar| {
                f(spearman(
                    &ps.iter().map(|p| g(&p.values)).collect::<Vec<_>>(),
                    &truth,
                ))
            };
            let _ = writeln!(
                out,
                "| {b} | {} | {} | {} | {} |",
                col(&|v| v.fqe),
                col(&|v| v.mb),
                col(&|v| v.avg),
                col(&|v| v.ssw)
            );
        }
        let _ = writeln!(out, "\n### Diagnostics\n");
        let _ = writeln!(
            out,
            "| pair | FQE converged / diverged / capped | MB clamped-reward share (mean over members) |\n|---|---|---|"
        );
        for p in &run.pairs {
            let c = |r| p.fqe_stops.iter().filter(|(s, _)| *s == r).count();
            let clamped = p.mb_clamped_share.iter().sum::<Scalar>()
                / p.mb_clamped_share.len().max(1) as Scalar;
            let _ = writeln!(
                out,
                "| {}/{} | {} / {} / {} | {} |",
                p.behavior,
                p.policy,
                c(StopReason::Converged),
                c(StopReason::Diverged),
                c(StopReason::Capped),
                f(clamped)
            );
        }
        let _ = writeln!(out, "\n### Logged data (Table 4)\n");
        let _ = writeln!(
            out,
            "| data | transitions | mean steps | mean return | reward shares |\n|---|---|---|---|---|"
        );
        for (b, d) in &run.data {
            let shares: Vec<String> = d
                .reward_shares
                .iter()
                .map(|(r, s)| format!("{r}: {:.2}%", 100.0 * s))
                .collect();
            let _ = writeln!(
                out,
                "| {b} | {} | {:.1} | {:.2} | {} |",
                d.transitions,
                d.mean_steps,
                d.mean_return,
                shares.join(", ")
            );
        }
        let _ = writeln!(out, "\n### Time per stage\n");
        for (stage, secs) in &run.timings {
            let _ = writeln!(out, "- {stage}: {secs:.1} s");
        }
        let _ = writeln!(out);
    }
    out
}

/// The per-pair MAE table of every run as CSV.
pub fn mae_csv(runs: &[EnvRun]) -> String {
    let mut out = format!("env,pair,{}\n", METHODS.join(","));
    for run in runs {
        for p in &run.pairs {
            let e = estimates(p);
            let cells: Vec<String> = e.mae.iter().map(|v| v.to_string()).collect();
            let _ = writeln!(out, "{},{},{}", run.env, e.pair, cells.join(","));
        }
    }
    out
}
