//! `ssw train-policies`: train DQN, pick the paper's five policies, write fixtures.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use clap::Args;
use ssw::Error;
use ssw::env::EnvId;
use ssw::policy::fixtures::{TrainPoliciesConfig, TrainedPolicies, train_policies};

use super::progress::Progress;

/// Arguments of `ssw train-policies`.
#[derive(Debug, Args)]
pub struct TrainPoliciesArgs {
    /// Environment: 2dworld or mountaincar.
    #[arg(long, value_parser = parse_env)]
    env: EnvId,
    /// Master seed (training seeds derive from it).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Directory of the fixtures; files go to DIR/<env>/{b1,b2,e1,e2,e3}.json.
    #[arg(long, default_value = "fixtures/policies")]
    out: PathBuf,
    /// Override the recipe's environment steps per seed (smoke runs).
    #[arg(long)]
    steps: Option<usize>,
    /// Override the steps between snapshots.
    #[arg(long)]
    snapshot_every: Option<usize>,
    /// Override the episodes per snapshot evaluation (default 1000).
    #[arg(long)]
    eval_episodes: Option<usize>,
    /// Override the steps before learning starts.
    #[arg(long)]
    learning_starts: Option<usize>,
    /// Write the fixtures even when the policy roles (docs/method.md §4) are not met (for
    /// smoke runs).
    #[arg(long)]
    allow_unmet_roles: bool,
}

fn parse_env(s: &str) -> Result<EnvId, String> {
    EnvId::parse(s).map_err(|e| e.to_string())
}

/// Trains, picks, writes.
pub fn run(args: TrainPoliciesArgs) -> Result<ExitCode, Error> {
    let mut config = TrainPoliciesConfig::for_env(args.env);
    if let Some(s) = args.steps {
        config.dqn.steps = s;
    }
    if let Some(s) = args.snapshot_every {
        config.dqn.snapshot_every = s;
    }
    if let Some(e) = args.eval_episodes {
        config.eval_episodes = e;
    }
    if let Some(l) = args.learning_starts {
        config.dqn.learning_starts = l;
    }
    let config = config.check()?;
    let progress = Progress::new();
    progress.stage(&format!(
        "training DQN on {} from {} seeds, {} steps each ({}-step returns)",
        args.env, config.seeds, config.dqn.steps, config.dqn.n_step
    ));
    let start = Instant::now();
    let bars: Vec<_> = (0..config.seeds)
        .map(|k| progress.bar(config.dqn.steps as u64, &format!("seed {k}")))
        .collect();
    let eval_bar = std::sync::OnceLock::new();
    let trained = train_policies(
        args.env,
        &config,
        args.seed,
        &|k, p| {
            bars[k].set_position(p.step as u64);
            bars[k].set_prefix(format!(
                "mean return {:.1}, eps {:.2}",
                p.recent_return, p.epsilon
            ));
        },
        &|n, total| {
            let bar = eval_bar.get_or_init(|| progress.bar(total as u64, "evaluating snapshots"));
            bar.set_position(n as u64);
        },
    )?;
    for b in &bars {
        b.finish();
    }
    if let Some(b) = eval_bar.get() {
        b.finish();
    }
    progress.stage(&format!(
        "trained and evaluated in {:.1} s",
        start.elapsed().as_secs_f64()
    ));
    print_candidates(&trained);
    if !trained.pick.met {
        for p in &trained.pick.problems {
            eprintln!("roles not met: {p}");
        }
        if !args.allow_unmet_roles {
            eprintln!(
                "error: the policy roles are not met (docs/method.md §4); nothing was written \
                 (use --allow-unmet-roles for smoke runs)"
            );
            return Ok(ExitCode::FAILURE);
        }
    }
    let dir = args.out.join(args.env.name());
    for f in &trained.fixtures {
        let path = dir.join(format!("{}.json", f.role));
        f.save(&path)?;
        println!("wrote {}", path.display());
    }
    Ok(ExitCode::SUCCESS)
}

/// Every evaluated snapshot, then the five picked policies.
fn print_candidates(trained: &TrainedPolicies) {
    println!("snapshot  seed  step     greedy   behavior  hazard");
    for (i, c) in trained.candidates.iter().enumerate() {
        println!(
            "{i:>8}  {:>4}  {:>7}  {:>8.2}  {:>8.2}  {:>6.3}",
            c.seed, c.step, c.greedy_value, c.behavior_value, c.hazard_share
        );
    }
    for f in &trained.fixtures {
        println!(
            "{}: seed {} step {} epsilon {} value {:.2} (hazard share {:.3})",
            f.role, f.train_seed, f.training_steps, f.epsilon, f.online_value, f.hazard_share
        );
    }
}
