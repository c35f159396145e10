//! The candidates' figure (`selection.svg`): each policy's value by every method of a
//! [`SelectionTable`], with its interval where it has one, and the true value when
//! given, in the reproduction's style and colours.

use std::fmt::Write as _;

use super::selection::SelectionTable;
use crate::Scalar;
use crate::svg::{Panel, document, legend, method_color, range};

/// The SVG of `table`: one column per policy, one offset mark per method (a bar for its
/// interval), and a black dash at the true value.
pub fn selection_figure(table: &SelectionTable) -> String {
    let n = table.policies.len().max(1);
    let (w, h) = (160.0 + 90.0 * n as Scalar, 380.0);
    let values = table.policies.iter().flat_map(|p| {
        let bounds = p.intervals.iter().flat_map(|(_, i)| [i.0, i.1]);
        p.values
            .iter()
            .map(|(_, v)| *v)
            .chain(bounds)
            .chain(p.truth)
            .collect::<Vec<_>>()
    });
    let panel = Panel {
        x: 70.0,
        y: 50.0,
        w: w - 190.0,
        h: h - 110.0,
        xr: (-0.5, n as Scalar - 0.5),
        yr: range(values),
    };
    let mut body = String::new();
    let names: Vec<&str> = table.policies.iter().map(|p| p.name.as_str()).collect();
    panel.category_axes(&mut body, "", &names, "policy value");
    let step = 0.7 / table.methods.len().max(1) as Scalar;
    for (j, &m) in table.methods.iter().enumerate() {
        let dx = -0.35 + step * (j as Scalar + 0.5);
        let color = method_color(m);
        for (i, p) in table.policies.iter().enumerate() {
            let x = i as Scalar + dx;
            if let Some(&(lo, hi)) = p.intervals.get(m) {
                panel.polyline(&mut body, &[(x, lo), (x, hi)], color, false);
            }
            if let Some(&v) = p.values.get(m) {
                panel.points(&mut body, &[(x, v)], color);
            }
        }
    }
    for (i, p) in table.policies.iter().enumerate() {
        if let Some(t) = p.truth {
            let x = i as Scalar;
            panel.polyline(&mut body, &[(x - 0.4, t), (x + 0.4, t)], "#000000", true);
        }
    }
    let mut entries: Vec<(String, &str, bool)> = table
        .methods
        .iter()
        .map(|&m| (m.name().to_string(), method_color(m), false))
        .collect();
    if table.policies.iter().any(|p| p.truth.is_some()) {
        entries.push(("true value".to_string(), "#000000", true));
    }
    legend(&mut body, w - 110.0, 60.0, &entries);
    if let Some(level) = table.interval_level {
        let _ = writeln!(
            body,
            r##"<text x="{:.1}" y="{:.1}" font-size="11">bars: {:.0}% intervals</text>"##,
            w - 110.0,
            70.0 + 16.0 * entries.len() as Scalar,
            level * 100.0
        );
    }
    document(w, h, "Candidate policies: value by method", &body)
}
