//! The analysis of a run's per-pair results (docs/method.md §11): every method's
//! per-tuple estimates with the ORACLE and PICK skylines, per-environment summaries
//! (Tables 2, 3), partition errors (Tables 5, 6), stability-error agreement (Table 7),
//! and rank correlation. Rendering lives in [`super::report`].

use serde::{Deserialize, Serialize};

use super::bvft::candidate_estimates;
use super::metrics::mae;
use super::pair::{PairResult, RewardVariant};
use crate::Scalar;
use crate::estimate::opera::weighted_medians;
use crate::estimate::{Method, MethodMap, average, query_medians};
use crate::predictions::Predictions;

/// Per-tuple estimates of every method for one pair.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PairEstimates {
    /// `behavior/policy`.
    pub pair: String,
    /// Estimates per method (every one of [`Method::PAPER`]), per tuple.
    pub estimates: MethodMap<Vec<Scalar>>,
    /// Mean absolute error per method.
    pub mae: MethodMap<Scalar>,
}

/// Every method's estimates for one pair (ORACLE per tuple, PICK per pair). OPERA's are
/// its weights on each tuple's two medians, BVFT's its chosen candidate's; either is NaN
/// (its MAE too) where the run has none.
pub fn estimates(p: &PairResult) -> PairEstimates {
    let e = &p.estimates;
    let bvft = e
        .bvft
        .as_ref()
        .and_then(|b| candidate_estimates(&b.selected, &e.fqe, &e.mb));
    let peers = Peers {
        opera: e.opera.as_ref().map(|o| o.alpha),
        bvft,
    };
    estimates_with(p, (&e.mb, &e.ssw, &e.sswpr), peers)
}

/// The peers' inputs to a pair's estimates: OPERA's weights and BVFT's pick.
#[derive(Default)]
struct Peers {
    opera: Option<(Scalar, Scalar)>,
    bvft: Option<Vec<Scalar>>,
}

/// Every method's estimates for one pair with another reward model's MB, SSW and SSWPR
/// (the peers' NaN: they are computed on the main reward model's members).
pub fn variant_estimates(p: &PairResult, v: &RewardVariant) -> PairEstimates {
    estimates_with(p, (&v.mb, &v.ssw, &v.sswpr), Peers::default())
}

fn estimates_with(
    p: &PairResult,
    (mb, ssw, sswpr): (&Predictions, &[Scalar], &[Scalar]),
    peers: Peers,
) -> PairEstimates {
    let n = p.truth.q.len();
    let fqe = query_medians(&p.estimates.fqe);
    let mb = query_medians(mb);
    let avg = average(&fqe, &mb);
    let oracle: Vec<Scalar> = (0..n)
        .map(|i| {
            if (fqe[i] - p.truth.q[i]).abs() <= (mb[i] - p.truth.q[i]).abs() {
                fqe[i]
            } else {
                mb[i]
            }
        })
        .collect();
    let pick = if mae(&fqe, &p.truth.q) <= mae(&mb, &p.truth.q) {
        fqe.clone()
    } else {
        mb.clone()
    };
    let opera = match peers.opera {
        Some((a_fqe, a_mb)) => weighted_medians(&[a_fqe, a_mb], &[&fqe, &mb]),
        None => vec![Scalar::NAN; n],
    };
    let bvft = peers.bvft.unwrap_or_else(|| vec![Scalar::NAN; n]);
    let estimates = MethodMap::from_iter([
        (Method::Fqe, fqe),
        (Method::Mb, mb),
        (Method::Avg, avg),
        (Method::Ssw, ssw.to_vec()),
        (Method::Sswpr, sswpr.to_vec()),
        (Method::Oracle, oracle),
        (Method::Pick, pick),
        (Method::Opera, opera),
        (Method::Bvft, bvft),
    ]);
    let mae = estimates.map(|_, e| mae(e, &p.truth.q));
    PairEstimates {
        pair: p.name(),
        estimates,
        mae,
    }
}

/// Table 2/3 row of one method over an environment's pairs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// The method.
    pub method: Method,
    /// Mean MAE over pairs.
    pub mean_mae: Scalar,
    /// Pairs where it has the lowest MAE among FQE, MB, AVG, SSW, SSWPR.
    pub best: usize,
    /// Pairs where it has the highest.
    pub worst: usize,
    /// Pairs where it beats both FQE and MB (for the combinations).
    pub beats_both: Option<usize>,
}

/// Summaries of every method over the pairs of one environment.
pub fn summarize(pairs: &[PairEstimates]) -> MethodMap<Summary> {
    MethodMap::from_fn(&Method::PAPER, |m| {
        let mean_mae =
            pairs.iter().map(|p| p.mae[m]).sum::<Scalar>() / pairs.len().max(1) as Scalar;
        let rank = |p: &PairEstimates, better: bool| {
            let target = Method::COMPETING.iter().map(|&c| p.mae[c]).fold(
                if better {
                    Scalar::INFINITY
                } else {
                    Scalar::NEG_INFINITY
                },
                |a, b| {
                    if better { a.min(b) } else { a.max(b) }
                },
            );
            m.competes() && p.mae[m] == target
        };
        let beats_both = |p: &&PairEstimates| p.mae[m] < p.mae[Method::Fqe].min(p.mae[Method::Mb]);
        Summary {
            method: m,
            mean_mae,
            best: pairs.iter().filter(|p| rank(p, true)).count(),
            worst: pairs.iter().filter(|p| rank(p, false)).count(),
            beats_both: m
                .is_combination()
                .then(|| pairs.iter().filter(beats_both).count()),
        }
    })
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
    pub mae_a: MethodMap<Scalar>,
    /// MAE per competing method on B.
    pub mae_b: MethodMap<Scalar>,
}

/// Partition errors of one pair.
pub fn partitions(p: &PairResult, e: &PairEstimates) -> Partitions {
    let n = p.truth.q.len();
    let (fqe, mb) = (&e.estimates[Method::Fqe], &e.estimates[Method::Mb]);
    let in_a: Vec<bool> = (0..n)
        .map(|i| (fqe[i] - p.truth.q[i]).abs() <= (mb[i] - p.truth.q[i]).abs())
        .collect();
    let part = |want: bool| -> MethodMap<Scalar> {
        MethodMap::from_fn(&Method::COMPETING, |m| {
            let errs: Vec<Scalar> = (0..n)
                .filter(|&i| in_a[i] == want)
                .map(|i| (e.estimates[m][i] - p.truth.q[i]).abs())
                .collect();
            if errs.is_empty() {
                Scalar::NAN
            } else {
                errs.iter().sum::<Scalar>() / errs.len() as Scalar
            }
        })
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
    let n = p.truth.q.len();
    let (mut agree, mut untied) = (0usize, 0usize);
    for i in 0..n {
        if p.estimates.u_fqe[i] == p.estimates.u_mb[i] {
            continue;
        }
        untied += 1;
        let fqe_err = (e.estimates[Method::Fqe][i] - p.truth.q[i]).abs();
        let mb_err = (e.estimates[Method::Mb][i] - p.truth.q[i]).abs();
        if (p.estimates.u_fqe[i] > p.estimates.u_mb[i]) == (fqe_err > mb_err) {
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
            [
                share(&p.estimates.u_fqe, 0.0),
                share(&p.estimates.u_fqe, 1.0),
            ],
            [share(&p.estimates.u_mb, 0.0), share(&p.estimates.u_mb, 1.0)],
        ],
    }
}

/// The paper's three claims about SSW and SSWPR, checked on one environment's summaries
/// (docs/method.md §11).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Claims {
    /// SSW and SSWPR have a lower mean MAE than AVG.
    pub below_avg: bool,
    /// Neither SSW nor SSWPR is the worst of FQE, MB, AVG, SSW, SSWPR on any pair.
    pub never_worst: bool,
    /// SSW and SSWPR each beat both FQE and MB in at least half the pairs.
    pub beats_both_half: bool,
    /// The numbers behind each verdict, in words.
    pub evidence: [String; 3],
}

/// Checks the three claims on `summaries` (of [`summarize`]) over `pairs` pairs.
pub fn claims(summaries: &MethodMap<Summary>, pairs: usize) -> Claims {
    let by = |m: Method| summaries.get(m);
    let (Some(avg), Some(ssw), Some(pr)) = (by(Method::Avg), by(Method::Ssw), by(Method::Sswpr))
    else {
        return Claims {
            below_avg: false,
            never_worst: false,
            beats_both_half: false,
            evidence: Default::default(),
        };
    };
    let (bs, bp) = (ssw.beats_both.unwrap_or(0), pr.beats_both.unwrap_or(0));
    Claims {
        below_avg: ssw.mean_mae < avg.mean_mae && pr.mean_mae < avg.mean_mae,
        never_worst: ssw.worst == 0 && pr.worst == 0,
        beats_both_half: 2 * bs >= pairs && 2 * bp >= pairs,
        evidence: [
            format!(
                "SSW {:.3}, SSWPR {:.3}, AVG {:.3}",
                ssw.mean_mae, pr.mean_mae, avg.mean_mae
            ),
            format!(
                "worst in {} (SSW) and {} (SSWPR) of {pairs} pairs",
                ssw.worst, pr.worst
            ),
            format!("beat both in {bs} (SSW) and {bp} (SSWPR) of {pairs} pairs"),
        ],
    }
}
