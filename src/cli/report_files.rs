//! A run's report files: figures (simulating the policies' trajectories), `report.md`
//! and one CSV per table, written by `ssw reproduce` for one run and for each seed.

use ssw::Error;
use ssw::experiment::EnvRun;
use ssw::experiment::figures::figure_set;
use ssw::experiment::report::{csv_tables, markdown};
use ssw::experiment::trajectories::policy_trajectories;

/// What [`write_report_to`] wrote.
pub struct Written {
    /// CSV file names.
    pub csv: Vec<String>,
    /// Number of figures.
    pub figures: usize,
}

/// Figures (simulating the policies' trajectories), `report.md` and one CSV per table,
/// into `out`, with the policies in `policies`.
pub fn write_report_to(
    out: &std::path::Path,
    policies: &std::path::Path,
    runs: &[EnvRun],
) -> Result<Written, Error> {
    let mut figure_files = Vec::new();
    let fig_dir = out.join("figures");
    for run in runs {
        let mut names = Vec::new();
        let trajectories = policy_trajectories(run.env, policies, run.seed)?;
        for (file, svg) in figure_set(run, &trajectories) {
            ssw::artifact::write_atomic(&fig_dir.join(&file), svg.as_bytes())?;
            names.push(format!("figures/{file}"));
        }
        figure_files.push((run.env, names));
    }
    ssw::artifact::write_atomic(
        &out.join("report.md"),
        markdown(runs, &figure_files).as_bytes(),
    )?;
    let mut csv = Vec::new();
    for (name, text) in csv_tables(runs) {
        ssw::artifact::write_atomic(&out.join(format!("{name}.csv")), text.as_bytes())?;
        csv.push(format!("{name}.csv"));
    }
    Ok(Written {
        csv,
        figures: figure_files.iter().map(|(_, f)| f.len()).sum(),
    })
}
