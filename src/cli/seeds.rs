//! `ssw reproduce --seeds`: each (seed, environment) unit of the plan (or of its shard)
//! as its own resumable run, side by side, then, without a shard, the merge
//! ([`ssw::experiment::merge`]).

use std::path::Path;
use std::process::ExitCode;

use ssw::Error;
use ssw::experiment::merge::merge as merge_units;
use ssw::experiment::seeds::{Plan, run_unit};

use super::progress::{Bars, Progress};

/// Runs the plan's units (this shard's), then, without a shard, merges.
pub fn run(plan: &Plan) -> Result<ExitCode, Error> {
    let mine = plan.units()?;
    let progress = Progress::new();
    let names: Vec<String> = mine
        .iter()
        .map(|u| format!("seed {} {}", u.seed, u.env))
        .collect();
    progress.stage(&format!(
        "== {} units ({:?} preset){}: {}",
        mine.len(),
        plan.preset,
        plan.shard
            .map_or(String::new(), |(k, n)| format!(", shard {k}/{n}")),
        names.join(", ")
    ));
    ssw::parallel::try_map(&mine, |&unit| {
        let bars = Bars::labelled(&progress, &format!("seed {} {}: ", unit.seed, unit.env));
        let done = run_unit(plan, unit, &bars);
        bars.finish();
        done
    })?;
    match plan.shard {
        Some((k, n)) => {
            println!(
                "shard {k}/{n}: {} unit(s) done; when every shard is, merge with `ssw report --out {}`",
                mine.len(),
                plan.out.display()
            );
            Ok(ExitCode::SUCCESS)
        }
        None => merge(&plan.out, &plan.policies),
    }
}

/// Merges whatever units under `out` are finished and says what was written.
pub fn merge(out: &Path, policies: &Path) -> Result<ExitCode, Error> {
    print!("{}", merge_units(out, policies)?);
    Ok(ExitCode::SUCCESS)
}
