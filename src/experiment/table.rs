//! One table of a report ([`Table`]), rendered both as Markdown and as CSV.

use std::fmt::Write as _;

/// One table of the report, rendered both as Markdown and as CSV.
#[derive(Clone, Debug, PartialEq)]
pub struct Table {
    /// File stem of its CSV (`mae`, `summary`, ...).
    pub name: &'static str,
    /// Heading in the Markdown report.
    pub title: String,
    /// Column names.
    pub header: Vec<String>,
    /// Rows of cells (numbers already formatted).
    pub rows: Vec<Vec<String>>,
}

impl Table {
    /// An empty table.
    pub fn new(name: &'static str, title: &str, header: &[&str]) -> Self {
        Table {
            name,
            title: title.to_string(),
            header: header.iter().map(|h| h.to_string()).collect(),
            rows: Vec::new(),
        }
    }

    /// The table in Markdown.
    pub fn markdown(&self) -> String {
        let mut out = format!(
            "| {} |\n|{}\n",
            self.header.join(" | "),
            "---|".repeat(self.header.len())
        );
        for r in &self.rows {
            let _ = writeln!(out, "| {} |", r.join(" | "));
        }
        out
    }

    /// The CSV header line: `prefix` column names, then the table's.
    pub fn csv_header(&self, prefix: &[&str]) -> String {
        let header: Vec<String> = prefix
            .iter()
            .map(|p| p.to_string())
            .chain(self.header.iter().map(|h| csv_cell(h)))
            .collect();
        format!("{}\n", header.join(","))
    }

    /// The table's rows in CSV under the header, each prefixed by `prefix` cells.
    pub fn csv_rows(&self, prefix: &[&str], out: &mut String) {
        for r in &self.rows {
            let cells: Vec<String> = prefix
                .iter()
                .map(|p| p.to_string())
                .chain(r.iter().map(|c| csv_cell(c)))
                .collect();
            let _ = writeln!(out, "{}", cells.join(","));
        }
    }
}

fn csv_cell(c: &str) -> String {
    if c.contains([',', '"', '\n']) {
        format!("\"{}\"", c.replace('"', "\"\""))
    } else {
        c.to_string()
    }
}
