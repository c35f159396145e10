//! A run's report files: the figures (simulating the policies' trajectories),
//! `report.md` and one CSV per table, written into one directory, as `ssw reproduce`
//! writes them for one run and for each seed of a run over seeds; beside them
//! `variants.md` and `variants.csv`, the variants beyond the paper.

use std::path::Path;

use super::figures::figure_set;
use super::report::{csv_tables, markdown};
use super::results::EnvRun;
use super::trajectories::policy_trajectories;
use super::variants::{variant_table, variants_markdown};
use crate::Result;
use crate::artifact::write_atomic;

/// What [`write_report_to`] wrote.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Written {
    /// CSV file names.
    pub csv: Vec<String>,
    /// Number of figures.
    pub figures: usize,
}

/// Figures (simulating the policies' trajectories), `report.md` and one CSV per table,
/// into `out`, with the policies in `policies`; each file written atomically.
///
/// # Errors
/// If a policy fixture cannot be read or a file cannot be written.
pub fn write_report_to(out: &Path, policies: &Path, runs: &[EnvRun]) -> Result<Written> {
    let mut figure_files = Vec::new();
    let fig_dir = out.join("figures");
    for run in runs {
        let mut names = Vec::new();
        let trajectories = policy_trajectories(run.env, policies, run.seed)?;
        for (file, svg) in figure_set(run, &trajectories) {
            write_atomic(&fig_dir.join(&file), svg.as_bytes())?;
            names.push(format!("figures/{file}"));
        }
        figure_files.push((run.env, names));
    }
    write_atomic(
        &out.join("report.md"),
        markdown(runs, &figure_files).as_bytes(),
    )?;
    let mut csv = Vec::new();
    for (name, text) in csv_tables(runs) {
        write_atomic(&out.join(format!("{name}.csv")), text.as_bytes())?;
        csv.push(format!("{name}.csv"));
    }
    // The variants beyond the paper, in files of their own.
    write_atomic(&out.join("variants.md"), variants_markdown(runs).as_bytes())?;
    let mut text = String::new();
    for run in runs {
        let t = variant_table(run);
        if text.is_empty() {
            text = t.csv_header(&["env"]);
        }
        t.csv_rows(&[run.env.name()], &mut text);
    }
    write_atomic(&out.join("variants.csv"), text.as_bytes())?;
    csv.push("variants.csv".to_string());
    Ok(Written {
        csv,
        figures: figure_files.iter().map(|(_, f)| f.len()).sum(),
    })
}
