//! SVG primitives for the report's figures: a plotting panel mapping data to pixels
//! with axes, ticks and labels, points, lines and rectangles, legends and the document
//! frame. Figures live in `experiment::figures` (the reproduction) and `evaluate::figure` (candidate policies).

use std::fmt::Write as _;

use crate::Scalar;
use crate::estimate::Method;

/// Colours of the methods, in [`Method::ALL`] order (colour-blind safe Okabe-Ito palette,
/// then Tol's wine for PSSW).
pub(crate) const COLORS: [&str; Method::COUNT] = [
    "#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000", "#999999",
    "#F0E442", "#882255", "#44AA99", "#117733", "#332288", "#DDCC77", "#AA4499", "#661100",
    "#6699CC", "#888833",
];

/// A method's colour in every figure.
pub(crate) fn method_color(m: Method) -> &'static str {
    COLORS[m.index()]
}

/// A plotting area inside an SVG document, mapping data to pixels.
pub(crate) struct Panel {
    pub(crate) x: Scalar,
    pub(crate) y: Scalar,
    pub(crate) w: Scalar,
    pub(crate) h: Scalar,
    pub(crate) xr: (Scalar, Scalar),
    pub(crate) yr: (Scalar, Scalar),
}

pub(crate) fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// Round tick positions covering `(lo, hi)`: about five at 1, 2 or 5 times a power of 10.
pub(crate) fn ticks(lo: Scalar, hi: Scalar) -> Vec<Scalar> {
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

pub(crate) fn tick_label(v: Scalar) -> String {
    let s = format!("{v:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".into() } else { s.to_string() }
}

/// A padded range of finite values (a unit range around a constant).
pub(crate) fn range(values: impl Iterator<Item = Scalar>) -> (Scalar, Scalar) {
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
    pub(crate) fn px(&self, v: Scalar) -> Scalar {
        self.x + (v - self.xr.0) / (self.xr.1 - self.xr.0) * self.w
    }
    pub(crate) fn py(&self, v: Scalar) -> Scalar {
        self.y + self.h - (v - self.yr.0) / (self.yr.1 - self.yr.0) * self.h
    }

    /// Frame, ticks, tick labels, axis labels and the panel's title.
    pub(crate) fn axes(&self, out: &mut String, title: &str, xlabel: &str, ylabel: &str) {
        let _ = writeln!(
            out,
            r##"<rect x="{:.1}" y="{:.1}" width="{:.1}" height="{:.1}" fill="none" stroke="#333"/>"##,
            self.x, self.y, self.w, self.h
        );
        for t in ticks(self.xr.0, self.xr.1) {
            self.x_tick(out, t, &tick_label(t));
        }
        self.y_axis_and_labels(out, title, xlabel, ylabel);
    }

    /// Frame, one labelled tick per category at `x = 0, 1, ...`, the y axis and the title.
    pub(crate) fn category_axes(
        &self,
        out: &mut String,
        title: &str,
        labels: &[&str],
        ylabel: &str,
    ) {
        let _ = writeln!(
            out,
            r##"<rect x="{:.1}" y="{:.1}" width="{:.1}" height="{:.1}" fill="none" stroke="#333"/>"##,
            self.x, self.y, self.w, self.h
        );
        for (i, label) in labels.iter().enumerate() {
            self.x_tick(out, i as Scalar, &esc(label));
        }
        self.y_axis_and_labels(out, title, "", ylabel);
    }

    fn x_tick(&self, out: &mut String, t: Scalar, label: &str) {
        let x = self.px(t);
        let _ = writeln!(
            out,
            r##"<line x1="{x:.1}" y1="{:.1}" x2="{x:.1}" y2="{:.1}" stroke="#333"/><text x="{x:.1}" y="{:.1}" font-size="11" text-anchor="middle">{label}</text>"##,
            self.y + self.h,
            self.y + self.h + 4.0,
            self.y + self.h + 16.0,
        );
    }

    /// Y ticks, both axis labels and the title.
    fn y_axis_and_labels(&self, out: &mut String, title: &str, xlabel: &str, ylabel: &str) {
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

    pub(crate) fn points(&self, out: &mut String, pts: &[(Scalar, Scalar)], color: &str) {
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

    pub(crate) fn polyline(
        &self,
        out: &mut String,
        pts: &[(Scalar, Scalar)],
        color: &str,
        dash: bool,
    ) {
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

    pub(crate) fn rect(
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
pub(crate) fn legend(out: &mut String, x: Scalar, y: Scalar, entries: &[(String, &str, bool)]) {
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

pub(crate) fn document(w: Scalar, h: Scalar, title: &str, body: &str) -> String {
    format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\" font-family=\"sans-serif\">\n<title>{}</title>\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n<text x=\"{:.1}\" y=\"22\" font-size=\"15\" text-anchor=\"middle\" font-weight=\"bold\">{}</text>\n{body}</svg>\n",
        esc(title),
        w / 2.0,
        esc(title)
    )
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
