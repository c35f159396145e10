//! `ssw collect`: log episodes of a fixture policy on the true environment.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use ssw::Error;
use ssw::data::collect;
use ssw::env::EnvId;
use ssw::policy::fixtures::PolicyFixture;

/// Arguments of `ssw collect`.
#[derive(Debug, Args)]
pub struct CollectArgs {
    /// Environment: 2dworld or mountaincar.
    #[arg(long, value_parser = |s: &str| EnvId::parse(s).map_err(|e| e.to_string()))]
    env: EnvId,
    /// The policy: a role (b1, b2, e1, e2, e3) of fixtures/policies/<env>/, or a path to a
    /// policy JSON file.
    #[arg(long)]
    policy: String,
    /// Number of episodes.
    #[arg(long, default_value_t = 1000)]
    episodes: usize,
    /// Seed of the episodes' random streams.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output CSV file (format: see `ssw::data`).
    #[arg(long)]
    out: PathBuf,
    /// Directory of the policy fixtures.
    #[arg(long, default_value = "fixtures/policies")]
    policies: PathBuf,
    /// Overwrite an existing output file.
    #[arg(long)]
    force: bool,
}

/// Collects, writes, summarizes.
pub fn run(args: CollectArgs) -> Result<ExitCode, Error> {
    let path = if args.policy.ends_with(".json") {
        PathBuf::from(&args.policy)
    } else {
        args.policies
            .join(args.env.name())
            .join(format!("{}.json", args.policy))
    };
    let fixture = PolicyFixture::load(&path)?;
    if fixture.env != args.env {
        return Err(Error::input(
            path.display().to_string(),
            format!("policy is for {}, not {}", fixture.env, args.env),
        ));
    }
    if args.out.exists() && !args.force {
        return Err(Error::input(
            args.out.display().to_string(),
            "exists; pass --force to overwrite it",
        ));
    }
    let env = args.env.env();
    let label = format!("collect/{}/{}", args.env, fixture.role);
    let data = collect(env, &fixture.policy, args.episodes, args.seed, &label)?;
    data.save_csv(&args.out)?;
    let s = data.summary();
    println!(
        "wrote {} ({} transitions, {} episodes)",
        args.out.display(),
        s.transitions,
        s.episodes
    );
    println!("mean steps per episode: {:.1}", s.mean_steps);
    println!("mean undiscounted reward per episode: {:.2}", s.mean_return);
    for (r, share) in &s.reward_shares {
        println!("reward {r:>5}: {:>6.2}% of steps", 100.0 * share);
    }
    Ok(ExitCode::SUCCESS)
}
