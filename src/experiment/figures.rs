//! The report's figures (docs/method.md §11), drawn as SVG text (primitives in `svg.rs`):
//! predicted vs true Q per method and pair, absolute-error histograms, 2DWorld tuples in
//! the x-y plane coloured by the better method, SSW vs SSWPR errors, policy
//! trajectories, and every method's MAE per pair side by side. Every figure has a title
//! naming its environment and pair, labelled axes and a legend. The trajectories are simulated by [`super::trajectories`].

use super::analysis::estimates;
use super::pair::PairResult;
use super::results::EnvRun;
use crate::Scalar;
use crate::env::EnvId;
use crate::env::two_d_world::PENALTY;
use crate::estimate::Method;
use crate::policy::Role;
use crate::states::States;
use crate::svg::{COLORS, Panel, document, legend, method_color as color, range};

/// The 2DWorld penalty grid as a light background (darker = larger penalty; the goal green).
fn two_d_world_background(p: &Panel, out: &mut String) {
    let cell = 5.0 / 6.0;
    for (j, row) in PENALTY.iter().enumerate() {
        for (i, &r) in row.iter().enumerate() {
            let fill = match r {
                r if r > 0.0 => "#d9f2d9",
                r if r <= -4.0 => "#f2b8b8",
                r if r <= -2.0 => "#f9dede",
                _ => "#ffffff",
            };
            let (x0, y0) = (i as Scalar * cell, j as Scalar * cell);
            p.rect(out, (x0, y0), (x0 + cell, y0 + cell), fill);
        }
    }
}

/// The methods whose per-tuple predictions the figures draw.
const PRED_METHODS: [Method; 5] = Method::COMPETING;

/// Predicted vs true Q for FQE, MB, AVG, SSW and SSWPR on one pair: five panels, the
/// diagonal dashed.
pub fn predicted_vs_true(env: EnvId, p: &PairResult) -> String {
    let e = estimates(p);
    let all = PRED_METHODS
        .iter()
        .flat_map(|&m| &e.estimates[m])
        .chain(&p.truth.q)
        .copied();
    let r = range(all);
    let mut body = String::new();
    for (col, m) in PRED_METHODS.into_iter().enumerate() {
        let panel = Panel {
            x: 70.0 + col as Scalar * 250.0,
            y: 60.0,
            w: 190.0,
            h: 190.0,
            xr: r,
            yr: r,
        };
        panel.axes(
            &mut body,
            &format!("{m} (MAE {:.2})", e.mae[m]),
            "true Q (discounted return)",
            "predicted Q",
        );
        panel.polyline(&mut body, &[(r.0, r.0), (r.1, r.1)], "#777", true);
        let pts: Vec<(Scalar, Scalar)> = p
            .truth
            .q
            .iter()
            .copied()
            .zip(e.estimates[m].iter().copied())
            .collect();
        panel.points(&mut body, &pts, color(m));
    }
    legend(
        &mut body,
        1070.0,
        300.0,
        &[
            ("one evaluation tuple".to_string(), "#555", false),
            ("predicted = true".to_string(), "#777", true),
        ],
    );
    document(
        1320.0,
        330.0,
        &format!(
            "{env} {}/{}: predicted vs true Q per method ({} tuples)",
            p.behavior,
            p.policy,
            p.truth.q.len()
        ),
        &body,
    )
}

/// Histograms (as outlines) of absolute errors of the five methods on one pair.
pub fn error_histograms(env: EnvId, p: &PairResult) -> String {
    let e = estimates(p);
    let errs: Vec<Vec<Scalar>> = PRED_METHODS
        .iter()
        .map(|&m| &e.estimates[m])
        .map(|est| {
            est.iter()
                .zip(&p.truth.q)
                .map(|(a, t)| (a - t).abs())
                .collect()
        })
        .collect();
    let (top, width, counts) = histograms(&errs, 30);
    let max = counts.iter().flatten().copied().max().unwrap_or(1).max(1);
    let panel = Panel {
        x: 80.0,
        y: 50.0,
        w: 560.0,
        h: 320.0,
        xr: (0.0, top),
        yr: (0.0, max as Scalar * 1.05),
    };
    let mut body = String::new();
    panel.axes(
        &mut body,
        &format!(
            "bin width {:.3}; the last bin holds everything beyond",
            width
        ),
        "absolute error |estimate - true Q| (reward units)",
        "tuples",
    );
    for (&m, c) in PRED_METHODS.iter().zip(&counts) {
        let mut pts = vec![(0.0, 0.0)];
        for (b, &n) in c.iter().enumerate() {
            let (x0, x1) = (b as Scalar * width, (b + 1) as Scalar * width);
            pts.push((x0, n as Scalar));
            pts.push((x1, n as Scalar));
        }
        pts.push((top, 0.0));
        panel.polyline(&mut body, &pts, color(m), false);
    }
    let entries: Vec<(String, &str, bool)> = PRED_METHODS
        .into_iter()
        .map(|m| (format!("{m} (MAE {:.2})", e.mae[m]), color(m), true))
        .collect();
    legend(&mut body, 660.0, 70.0, &entries);
    document(
        840.0,
        420.0,
        &format!(
            "{env} {}/{}: absolute errors per method",
            p.behavior, p.policy
        ),
        &body,
    )
}

/// Shared bins for several samples: `bins` bins of equal width up to the 99th percentile
/// of all values (larger ones go to the last bin). Returns the top, the width and each
/// sample's counts.
fn histograms(samples: &[Vec<Scalar>], bins: usize) -> (Scalar, Scalar, Vec<Vec<usize>>) {
    let mut sorted: Vec<Scalar> = samples
        .iter()
        .flatten()
        .copied()
        .filter(|v| v.is_finite())
        .collect();
    sorted.sort_by(Scalar::total_cmp);
    // Bins up to the 99th percentile; larger errors go to the last bin.
    let top = sorted
        .get(((sorted.len() as Scalar * 0.99) as usize).min(sorted.len().saturating_sub(1)))
        .copied()
        .unwrap_or(1.0)
        .max(1e-9);
    let width = top / bins as Scalar;
    let counts: Vec<Vec<usize>> = samples
        .iter()
        .map(|es| {
            let mut c = vec![0; bins];
            for &v in es {
                if v.is_finite() {
                    c[((v / width) as usize).min(bins - 1)] += 1;
                }
            }
            c
        })
        .collect();
    (top, width, counts)
}

/// 2DWorld tuples in the x-y plane, coloured by which of FQE and MB errs less, over the
/// penalty grid.
pub fn better_method_map(p: &PairResult) -> String {
    let e = estimates(p);
    let panel = Panel {
        x: 70.0,
        y: 50.0,
        w: 400.0,
        h: 400.0,
        xr: (0.0, 5.0),
        yr: (0.0, 5.0),
    };
    let mut body = String::new();
    two_d_world_background(&panel, &mut body);
    let (mut fqe, mut mb) = (Vec::new(), Vec::new());
    for (i, s) in p.truth.states.rows().enumerate() {
        let fe = (e.estimates[Method::Fqe][i] - p.truth.q[i]).abs();
        let me = (e.estimates[Method::Mb][i] - p.truth.q[i]).abs();
        if fe <= me { &mut fqe } else { &mut mb }.push((s[0], s[1]));
    }
    let share = fqe.len() as Scalar / p.truth.states.len().max(1) as Scalar;
    panel.points(&mut body, &fqe, color(Method::Fqe));
    panel.points(&mut body, &mb, color(Method::Mb));
    panel.axes(
        &mut body,
        &format!("FQE better on {:.0}% of tuples", 100.0 * share),
        "x position",
        "y position",
    );
    legend(
        &mut body,
        490.0,
        70.0,
        &[
            ("FQE errs less".to_string(), color(Method::Fqe), false),
            ("MB errs less".to_string(), color(Method::Mb), false),
            ("cell penalty -2".to_string(), "#f9dede", false),
            ("cell penalty -4".to_string(), "#f2b8b8", false),
            ("goal (+10)".to_string(), "#d9f2d9", false),
        ],
    );
    document(
        640.0,
        500.0,
        &format!(
            "2dworld {}/{}: tuples by the better method",
            p.behavior, p.policy
        ),
        &body,
    )
}

/// Per-tuple absolute errors of SSW against SSWPR over every pair of a run.
pub fn ssw_vs_sswpr(run: &EnvRun) -> String {
    let errs: Vec<Vec<(Scalar, Scalar)>> = run
        .pairs
        .iter()
        .map(|p| {
            p.estimates
                .ssw
                .iter()
                .zip(&p.estimates.sswpr)
                .zip(&p.truth.q)
                .map(|((a, b), t)| ((a - t).abs(), (b - t).abs()))
                .collect()
        })
        .collect();
    let r = range(errs.iter().flatten().flat_map(|&(a, b)| [a, b]));
    let r = (0.0, r.1);
    let panel = Panel {
        x: 80.0,
        y: 50.0,
        w: 420.0,
        h: 420.0,
        xr: r,
        yr: r,
    };
    let mut body = String::new();
    panel.axes(
        &mut body,
        "below the diagonal: SSWPR errs less",
        "|SSW - true Q|",
        "|SSWPR - true Q|",
    );
    panel.polyline(&mut body, &[(r.0, r.0), (r.1, r.1)], "#777", true);
    let mut entries = Vec::new();
    for (i, (p, pts)) in run.pairs.iter().zip(&errs).enumerate() {
        let color = COLORS[i % COLORS.len()];
        panel.points(&mut body, pts, color);
        entries.push((
            format!(
                "{}/{} (MAE {:.2} vs {:.2})",
                p.behavior,
                p.policy,
                p.estimates.mae[Method::Ssw],
                p.estimates.mae[Method::Sswpr]
            ),
            color,
            false,
        ));
    }
    entries.push(("equal error".to_string(), "#777", true));
    legend(&mut body, 520.0, 70.0, &entries);
    document(
        800.0,
        520.0,
        &format!("{}: SSW vs SSWPR absolute error per tuple", run.env),
        &body,
    )
}

/// Every method's MAE per pair side by side: one group of bars per pair, one bar per
/// method the run computed (BVFT's only where it ran).
pub fn mae_per_pair(run: &EnvRun) -> String {
    let est: Vec<_> = run.pairs.iter().map(estimates).collect();
    let shown: Vec<Method> = Method::PAPER
        .into_iter()
        .filter(|&m| est.iter().any(|e| e.mae[m].is_finite()))
        .collect();
    let top = range(est.iter().flat_map(|e| shown.iter().map(|&m| e.mae[m]))).1;
    let panel = Panel {
        x: 80.0,
        y: 50.0,
        w: 640.0,
        h: 360.0,
        xr: (-0.5, est.len() as Scalar - 0.5),
        yr: (0.0, top.max(Scalar::MIN_POSITIVE)),
    };
    let mut body = String::new();
    let width = 0.8 / shown.len().max(1) as Scalar;
    for (i, e) in est.iter().enumerate() {
        for (j, &m) in shown.iter().enumerate() {
            let v = e.mae[m];
            if v.is_finite() {
                let x0 = i as Scalar - 0.4 + j as Scalar * width;
                panel.rect(&mut body, (x0, 0.0), (x0 + width, v), color(m));
            }
        }
    }
    let labels: Vec<&str> = est.iter().map(|e| e.pair.as_str()).collect();
    panel.category_axes(
        &mut body,
        "ORACLE and PICK need the truth; OPERA and BVFT use data alone",
        &labels,
        "MAE over the tuples",
    );
    let entries: Vec<(String, &str, bool)> = shown
        .iter()
        .map(|&m| {
            let mean = est.iter().map(|e| e.mae[m]).sum::<Scalar>() / est.len() as Scalar;
            (format!("{m} (mean {mean:.2})"), color(m), false)
        })
        .collect();
    legend(&mut body, 740.0, 70.0, &entries);
    document(
        960.0,
        460.0,
        &format!("{}: every method's MAE per pair", run.env),
        &body,
    )
}

/// Trajectories of each policy on the true environment: `(role, episodes of states)`.
/// 2DWorld in the x-y plane over the penalty grid; Mountain Car in position-velocity.
pub fn trajectories(env: EnvId, runs: &[(Role, Vec<States>)]) -> String {
    let (xr, yr, xl, yl) = match env {
        EnvId::TwoDWorld => ((0.0, 5.0), (0.0, 5.0), "x position", "y position"),
        EnvId::MountainCar => ((-1.2, 0.6), (-0.07, 0.07), "position", "velocity"),
    };
    let panel = Panel {
        x: 80.0,
        y: 50.0,
        w: 420.0,
        h: 420.0,
        xr,
        yr,
    };
    let mut body = String::new();
    if env == EnvId::TwoDWorld {
        two_d_world_background(&panel, &mut body);
    }
    let mut entries = Vec::new();
    for (i, (role, episodes)) in runs.iter().enumerate() {
        let color = COLORS[i % COLORS.len()];
        for ep in episodes {
            let pts: Vec<(Scalar, Scalar)> = ep.rows().map(|s| (s[0], s[1])).collect();
            panel.polyline(&mut body, &pts, color, false);
        }
        entries.push((format!("{role} ({} episodes)", episodes.len()), color, true));
    }
    panel.axes(&mut body, "from reset states, true dynamics", xl, yl);
    legend(&mut body, 520.0, 70.0, &entries);
    document(760.0, 520.0, &format!("{env}: policy trajectories"), &body)
}

/// Every figure of one environment's run as `(file name, SVG)`: per pair predicted vs
/// true and error histograms (and for 2DWorld the better-method map), SSW vs SSWPR, and
/// the policies' trajectories (`(role, episodes)`, from
/// [`super::trajectories::policy_trajectories`]).
pub fn figure_set(run: &EnvRun, trajectories_of: &[(Role, Vec<States>)]) -> Vec<(String, String)> {
    let env = run.env;
    let mut out = Vec::new();
    for p in &run.pairs {
        let stem = format!("{env}-{}-{}", p.behavior, p.policy);
        out.push((
            format!("{stem}-predicted-vs-true.svg"),
            predicted_vs_true(env, p),
        ));
        out.push((
            format!("{stem}-error-histogram.svg"),
            error_histograms(env, p),
        ));
        if env == EnvId::TwoDWorld {
            out.push((format!("{stem}-better-method.svg"), better_method_map(p)));
        }
    }
    out.push((format!("{env}-ssw-vs-sswpr.svg"), ssw_vs_sswpr(run)));
    out.push((format!("{env}-mae-per-pair.svg"), mae_per_pair(run)));
    out.push((
        format!("{env}-trajectories.svg"),
        trajectories(env, trajectories_of),
    ));
    out
}
