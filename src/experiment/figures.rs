//! The report's SVG figures (SPEC 11), drawn directly as SVG text: predicted vs true Q
//! per method and pair, absolute-error histograms, 2DWorld tuples in the x-y plane
//! coloured by the better method, SSW vs SSWPR errors, and policy trajectories. Every
//! figure has a title naming its environment and pair, labelled axes and a legend.

use std::fmt::Write as _;

use std::path::Path;

use super::pipeline::{EnvRun, PairResult, ROLES};
use super::report::{METHODS, estimates};
use crate::env::EnvId;
use crate::env::two_d_world::{GOAL, PENALTY};
use crate::policy::fixtures::PolicyFixture;
use crate::{Result, Scalar};

/// Colours of the methods, in [`METHODS`] order (colour-blind safe Okabe-Ito palette).
const COLORS: [&str; 8] = [
    "#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000", "#F0E442",
];

/// A plotting area inside an SVG document, mapping data to pixels.
struct Panel {
    x: Scalar,
    y: Scalar,
    w: Scalar,
    h: Scalar,
    xr: (Scalar, Scalar),
    yr: (Scalar, Scalar),
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// Round tick positions covering `(lo, hi)`: about five at 1, 2 or 5 times a power of 10.
fn ticks(lo: Scalar, hi: Scalar) -> Vec<Scalar> {
    let span = (hi - lo).abs().max(1e-12);
    let raw = span / 5.0;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| span / s <= 6.0)
        .unwrap_or(10.0 * mag);
    let mut t = (lo / step).ceil() * step;
    let mut out = Vec::new();
    while t <= hi + 1e-9 * span {
        out.push(if t.abs() < 1e-12 * span { 0.0 } else { t });
        t += step;
    }
    out
}

fn tick_label(v: Scalar) -> String {
    let s = format!("{v:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".into() } else { s.to_string() }
}

/// A padded range of finite values (a unit range around a constant).
fn range(values: impl Iterator<Item = Scalar>) -> (Scalar, Scalar) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((Scalar::INFINITY, Scalar::NEG_INFINITY), |(l, h), v| {
            (l.min(v), h.max(v))
        });
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo < 1e-9 {
        return (lo - 0.5, hi + 0.5);
    }
    let pad = 0.04 * (hi - lo);
    (lo - pad, hi + pad)
}

impl Panel {
    fn px(&self, v: Scalar) -> Scalar {
        self.x + (v - self.xr.0) / (self.xr.1 - self.xr.0) * self.w
    }
    fn py(&self, v: Scalar) -> Scalar {
        self.y + self.h - (v - self.yr.0) / (self.yr.1 - self.yr.0) * self.h
    }

    /// Frame, ticks, tick labels, axis labels and the panel's title.
    fn axes(&self, out: &mut String, title: &str, xlabel: &str, ylabel: &str) {
        let _ = writeln!(
            out,
            r##"<rect x="{:.1}" y="{:.1}" width="{:.1}" height="{:.1}" fill="none" stroke="#333"/>"##,
            self.x, self.y, self.w, self.h
        );
        for t in ticks(self.xr.0, self.xr.1) {
            let x = self.px(t);
            let _ = writeln!(
                out,
                r##"<line x1="{x:.1}" y1="{:.1}" x2="{x:.1}" y2="{:.1}" stroke="#333"/><text x="{x:.1}" y="{:.1}" font-size="11" text-anchor="middle">{}</text>"##,
                self.y + self.h,
                self.y + self.h + 4.0,
                self.y + self.h + 16.0,
                tick_label(t)
            );
        }
        for t in ticks(self.yr.0, self.yr.1) {
            let y = self.py(t);
            let _ = writeln!(
                out,
                r##"<line x1="{:.1}" y1="{y:.1}" x2="{:.1}" y2="{y:.1}" stroke="#333"/><text x="{:.1}" y="{:.1}" font-size="11" text-anchor="end">{}</text>"##,
                self.x - 4.0,
                self.x,
                self.x - 6.0,
                y + 4.0,
                tick_label(t)
            );
        }
        let _ = writeln!(
            out,
            r##"<text x="{:.1}" y="{:.1}" font-size="12" text-anchor="middle">{}</text>"##,
            self.x + self.w / 2.0,
            self.y + self.h + 34.0,
            esc(xlabel)
        );
        let (lx, ly) = (self.x - 46.0, self.y + self.h / 2.0);
        let _ = writeln!(
            out,
            r##"<text x="{lx:.1}" y="{ly:.1}" font-size="12" text-anchor="middle" transform="rotate(-90 {lx:.1} {ly:.1})">{}</text>"##,
            esc(ylabel)
        );
        let _ = writeln!(
            out,
            r##"<text x="{:.1}" y="{:.1}" font-size="13" text-anchor="middle" font-weight="bold">{}</text>"##,
            self.x + self.w / 2.0,
            self.y - 8.0,
            esc(title)
        );
    }

    fn points(&self, out: &mut String, pts: &[(Scalar, Scalar)], color: &str) {
        let _ = write!(out, r##"<g fill="{color}" fill-opacity="0.55">"##);
        for &(x, y) in pts {
            if x.is_finite() && y.is_finite() {
                let _ = write!(
                    out,
                    r##"<circle cx="{:.1}" cy="{:.1}" r="2.2"/>"##,
                    self.px(x.clamp(self.xr.0, self.xr.1)),
                    self.py(y.clamp(self.yr.0, self.yr.1))
                );
            }
        }
        let _ = writeln!(out, "</g>");
    }

    fn polyline(&self, out: &mut String, pts: &[(Scalar, Scalar)], color: &str, dash: bool) {
        let d: Vec<String> = pts
            .iter()
            .map(|&(x, y)| format!("{:.1},{:.1}", self.px(x), self.py(y)))
            .collect();
        let dash = if dash {
            r##" stroke-dasharray="5 4""##
        } else {
            ""
        };
        let _ = writeln!(
            out,
            r##"<polyline points="{}" fill="none" stroke="{color}" stroke-width="1.5"{dash}/>"##,
            d.join(" ")
        );
    }

    fn rect(
        &self,
        out: &mut String,
        (x0, y0): (Scalar, Scalar),
        (x1, y1): (Scalar, Scalar),
        fill: &str,
    ) {
        let (a, b) = (self.px(x0), self.px(x1));
        let (c, d) = (self.py(y1), self.py(y0));
        let _ = writeln!(
            out,
            r##"<rect x="{a:.1}" y="{c:.1}" width="{:.1}" height="{:.1}" fill="{fill}"/>"##,
            b - a,
            d - c
        );
    }
}

/// A legend box at `(x, y)`: a swatch and a label per entry (`line` draws a line swatch).
fn legend(out: &mut String, x: Scalar, y: Scalar, entries: &[(String, &str, bool)]) {
    for (i, (label, color, line)) in entries.iter().enumerate() {
        let yy = y + 16.0 * i as Scalar;
        if *line {
            let _ = write!(
                out,
                r##"<line x1="{x:.1}" y1="{yy:.1}" x2="{:.1}" y2="{yy:.1}" stroke="{color}" stroke-width="2"/>"##,
                x + 14.0
            );
        } else {
            let _ = write!(
                out,
                r##"<circle cx="{:.1}" cy="{yy:.1}" r="4" fill="{color}"/>"##,
                x + 7.0
            );
        }
        let _ = writeln!(
            out,
            r##"<text x="{:.1}" y="{:.1}" font-size="11">{}</text>"##,
            x + 20.0,
            yy + 4.0,
            esc(label)
        );
    }
}

fn document(w: Scalar, h: Scalar, title: &str, body: &str) -> String {
    format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\" font-family=\"sans-serif\">\n<title>{}</title>\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n<text x=\"{:.1}\" y=\"22\" font-size=\"15\" text-anchor=\"middle\" font-weight=\"bold\">{}</text>\n{body}</svg>\n",
        esc(title),
        w / 2.0,
        esc(title)
    )
}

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
    let _ = GOAL;
}

const PRED_METHODS: usize = 5;

/// Predicted vs true Q for FQE, MB, AVG, SSW and SSWPR on one pair: five panels, the
/// diagonal dashed.
pub fn predicted_vs_true(env: EnvId, p: &PairResult) -> String {
    let e = estimates(p);
    let all = e.estimates[..PRED_METHODS]
        .iter()
        .flatten()
        .chain(&p.truth)
        .copied();
    let r = range(all);
    let mut body = String::new();
    for m in 0..PRED_METHODS {
        let panel = Panel {
            x: 70.0 + m as Scalar * 250.0,
            y: 60.0,
            w: 190.0,
            h: 190.0,
            xr: r,
            yr: r,
        };
        panel.axes(
            &mut body,
            &format!("{} (MAE {:.2})", METHODS[m], e.mae[m]),
            "true Q (discounted return)",
            "predicted Q",
        );
        panel.polyline(&mut body, &[(r.0, r.0), (r.1, r.1)], "#777", true);
        let pts: Vec<(Scalar, Scalar)> = p
            .truth
            .iter()
            .copied()
            .zip(e.estimates[m].iter().copied())
            .collect();
        panel.points(&mut body, &pts, COLORS[m]);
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
            p.truth.len()
        ),
        &body,
    )
}

/// Histograms (as outlines) of absolute errors of the five methods on one pair.
pub fn error_histograms(env: EnvId, p: &PairResult) -> String {
    let e = estimates(p);
    let errs: Vec<Vec<Scalar>> = e.estimates[..PRED_METHODS]
        .iter()
        .map(|est| {
            est.iter()
                .zip(&p.truth)
                .map(|(a, t)| (a - t).abs())
                .collect()
        })
        .collect();
    let mut sorted: Vec<Scalar> = errs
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
    let bins = 30;
    let width = top / bins as Scalar;
    let counts: Vec<Vec<usize>> = errs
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
    for (m, c) in counts.iter().enumerate() {
        let mut pts = vec![(0.0, 0.0)];
        for (b, &n) in c.iter().enumerate() {
            let (x0, x1) = (b as Scalar * width, (b + 1) as Scalar * width);
            pts.push((x0, n as Scalar));
            pts.push((x1, n as Scalar));
        }
        pts.push((top, 0.0));
        panel.polyline(&mut body, &pts, COLORS[m], false);
    }
    let entries: Vec<(String, &str, bool)> = (0..PRED_METHODS)
        .map(|m| {
            (
                format!("{} (MAE {:.2})", METHODS[m], e.mae[m]),
                COLORS[m],
                true,
            )
        })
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
    for (i, s) in p.states.iter().enumerate() {
        let fe = (e.estimates[0][i] - p.truth[i]).abs();
        let me = (e.estimates[1][i] - p.truth[i]).abs();
        if fe <= me { &mut fqe } else { &mut mb }.push((s[0], s[1]));
    }
    let share = fqe.len() as Scalar / p.states.len().max(1) as Scalar;
    panel.points(&mut body, &fqe, COLORS[0]);
    panel.points(&mut body, &mb, COLORS[1]);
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
            ("FQE errs less".to_string(), COLORS[0], false),
            ("MB errs less".to_string(), COLORS[1], false),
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
            p.ssw
                .iter()
                .zip(&p.sswpr)
                .zip(&p.truth)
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
                p.behavior, p.policy, p.mae.ssw, p.mae.sswpr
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

/// Trajectories of each policy on the true environment: `(role, episodes of states)`.
/// 2DWorld in the x-y plane over the penalty grid; Mountain Car in position-velocity.
pub fn trajectories(env: EnvId, runs: &[(String, Vec<Vec<Vec<Scalar>>>)]) -> String {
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
            let pts: Vec<(Scalar, Scalar)> = ep.iter().map(|s| (s[0], s[1])).collect();
            panel.polyline(&mut body, &pts, color, false);
        }
        entries.push((format!("{role} ({} episodes)", episodes.len()), color, true));
    }
    panel.axes(&mut body, "from reset states, true dynamics", xl, yl);
    legend(&mut body, 520.0, 70.0, &entries);
    document(760.0, 520.0, &format!("{env}: policy trajectories"), &body)
}

/// Episodes of each policy drawn in the trajectories figure.
pub const TRAJECTORY_EPISODES: usize = 5;

/// Every figure of one environment's run as `(file name, SVG)`: per pair predicted vs
/// true and error histograms (and for 2DWorld the better-method map), SSW vs SSWPR, and
/// the trajectories of the policies in `fixtures/<env>/` (stream `"figures/<env>/<role>"`).
pub fn figure_set(run: &EnvRun, fixtures: &Path) -> Result<Vec<(String, String)>> {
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
    let trajectories_of: Vec<(String, Vec<Vec<Vec<Scalar>>>)> = ROLES
        .iter()
        .map(|role| {
            let f = PolicyFixture::load(&fixtures.join(env.name()).join(format!("{role}.json")))?;
            let t = crate::data::trajectories(
                env.env(),
                &f.policy,
                TRAJECTORY_EPISODES,
                run.seed,
                &format!("figures/{env}/{role}"),
            )?;
            Ok((role.to_string(), t))
        })
        .collect::<Result<_>>()?;
    out.push((
        format!("{env}-trajectories.svg"),
        trajectories(env, &trajectories_of),
    ));
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_round_and_cover_the_range() {
        assert_eq!(ticks(0.0, 5.0), vec![0.0, 1.0, 2.0, 3.0, 4.0, 5.0]);
        let t = ticks(-83.0, 12.0);
        assert!(t.iter().all(|v| (v / 20.0).fract() == 0.0), "{t:?}");
        assert!(t.first().is_some_and(|&v| v >= -83.0) && t.last().is_some_and(|&v| v <= 12.0));
        assert_eq!(tick_label(0.5), "0.5");
        assert_eq!(tick_label(-20.0), "-20");
    }

    #[test]
    fn labels_are_escaped() {
        let doc = document(10.0, 10.0, "a < b & c", "");
        assert!(doc.contains("a &lt; b &amp; c"));
    }
}
