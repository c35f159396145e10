//! `ssw report`: merge the (seed, environment) units that shards of `ssw reproduce --seeds`
//! finished in one output directory into each seed's report and the aggregate over seeds.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use ssw::Error;

/// Arguments of `ssw report`.
#[derive(Debug, Args)]
pub struct ReportArgs {
    /// The output directory the shards wrote into (holding seed-<n>/<env>/run.json).
    #[arg(long, default_value = "results")]
    out: PathBuf,
    /// Directory of the policy fixtures (for the trajectory figures).
    #[arg(long, default_value = "fixtures/policies")]
    policies: PathBuf,
}

/// Merges whatever units are finished; names those missing; refuses units of different
/// configurations or crate versions.
pub fn run(args: ReportArgs) -> Result<ExitCode, Error> {
    super::seeds::merge(&args.out, &args.policies)
}
