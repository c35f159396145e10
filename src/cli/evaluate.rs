//! `ssw evaluate`: a policy's value (and any query's Q) from a user's own logged data,
//! by FQE, model-based, AVG, SSW and SSWPR, for discrete actions or a box of continuous
//! ones (the spec says which; the log, queries and policy are read accordingly).
//!
//! Every input is read and checked before anything is fitted; an existing output
//! directory is refused unless `--force` is given, and the result is written atomically.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::Args;
use ssw::Error;
use ssw::data::log::Log;
use ssw::env::{ActionSpace, Task, TaskSpec, UserTask};
use ssw::evaluate::summary::{summary, traffic};
use ssw::evaluate::{
    EvalPolicy, EvaluateConfig, EvaluateInputs, EvaluatedActions, Evaluation, evaluate,
    load_box_queries, load_policy, load_queries,
};
use ssw::nn::Precision;
use ssw::ope::{FqeConfig, KeepRule, MbeConfig, Perturbation, RewardModel, Termination};
use ssw::policy::process::ProcessPolicy;
use ssw::states::{QuerySet, States};

use super::parse_from_str;
use super::progress::{Bars, Progress};
use ssw::progress::Progress as _;

/// Arguments of `ssw evaluate`.
#[derive(Debug, Args)]
pub struct EvaluateArgs {
    /// The logged transitions: CSV, JSON lines or a NumPy archive (.npz).
    ///
    /// The CSV that `ssw collect` writes
    /// (episode,t,s0..,action,reward,next_s0..,done) or JSON lines with the same fields
    /// (state and next_state as arrays). Instead of done, Gymnasium's terminated and
    /// truncated columns (or fields): FQE bootstraps through a truncation and stops at a
    /// termination. done alone means terminated, except done on the step reaching the
    /// spec's horizon of a task without a time feature, read as the time limit's cut.
    /// Or a NumPy archive (.npz) of arrays, one row per transition, by D4RL's names
    /// (observations, actions, rewards, terminals, timeouts, optional next_observations)
    /// or Minari's (terminations, truncations for the flags); without next_observations
    /// the next state is the following row of the episode, or, when observations has one
    /// row more per episode, each episode's final observation. Actions: integers or
    /// one-hot floats. For a spec with a box of actions (action_low, action_high) the
    /// CSV has a0..a{k-1} in place of action, JSON lines an action array, the archive
    /// float actions of shape n x k; an action outside the box is an error unless
    /// --clamp-actions. See docs/inputs.md and docs/continuous.md.
    #[arg(long)]
    data: PathBuf,
    /// The policy to evaluate: network JSON, PyTorch/JAX .npz, or an action-table CSV.
    ///
    /// A network policy JSON (as in fixtures/policies/); a NumPy
    /// archive (.npz) of an MLP as torch.nn.Sequential(...).state_dict() names it
    /// (0.weight (out x in), 0.bias, 2.weight, ...) plus activation ("relu" or "tanh")
    /// and optional input_low/input_high or input_mean/input_std and epsilon, greedy in
    /// its outputs (see docs/inputs.md for the PyTorch and JAX export); or a CSV table
    /// episode,t,action of its action at each logged state (FQE only). For a box of
    /// actions: an actor archive with action_squash "tanh" (TD3, DDPG, SAC) or "clip"
    /// (linear, PPO) and, for a Gaussian actor, log_std (PPO) or a log_std.weight/bias
    /// head (SAC), or an actor JSON (net, scaler, squash, log_std); see
    /// docs/continuous.md for the export lines.
    #[arg(
        long,
        required_unless_present = "policy_command",
        conflicts_with = "policy_command"
    )]
    policy: Option<PathBuf>,
    /// The policy as any program (instead of --policy), quoted as in a shell.
    ///
    /// "PROGRAM ARGS...", split into words as a shell splits them (quote a path with a
    /// space), started once. Per batch of states ssw writes one JSON line
    /// {"batch": N, "states": [[s0, s1, ..], ..]} to its standard input and reads one line
    /// back: {"actions": [a, ..]} or {"probabilities": [[p0, p1, ..], ..]} (see
    /// docs/inputs.md). For a box of actions the request also carries "seeds": [..], one
    /// per state, and the answer is {"actions": [[a0, ..], ..]}, one vector per state
    /// within the bounds; a stochastic program seeds each state's draw with its seed, so
    /// its actions depend only on --seed. A program that exits, answers wrongly or stays
    /// silent past --policy-timeout stops the command with an error naming the batch.
    #[arg(long, value_name = "COMMAND")]
    policy_command: Option<String>,
    /// Seconds to wait for each answer of --policy-command.
    #[arg(long, default_value_t = 30.0)]
    policy_timeout: f64,
    /// The task spec (JSON): discount, horizon, actions, state bounds, termination rule.
    ///
    /// Fields: gamma, horizon, n_actions (or action_low and action_high: a box of
    /// continuous actions, one bound pair per dimension), lower, upper, optional
    /// time_feature and
    /// the declared termination rule: a goal box, terminate_outside (the box an episode
    /// ends on leaving), terminate_inside (boxes it ends on entering). See docs/inputs.md.
    #[arg(long)]
    spec: PathBuf,
    /// Optional (state, action) queries: CSV with header s0,...,s{d-1},action (or
    /// a0,...,a{k-1} for a box of actions).
    #[arg(long)]
    queries: Option<PathBuf>,
    /// Output directory (must not exist unless --force); gets evaluation.json.
    #[arg(long, default_value = "evaluation")]
    out: PathBuf,
    /// Write into an existing output directory, replacing its evaluation.json.
    #[arg(long)]
    force: bool,
    /// Clamp logged states outside the spec's bounds (with a warning) instead of failing.
    #[arg(long)]
    clamp_states: bool,
    /// Clamp logged continuous actions outside the spec's action bounds (with a warning)
    /// instead of failing.
    #[arg(long)]
    clamp_actions: bool,
    /// Draws of a stochastic continuous policy's action per state [default: 1].
    ///
    /// For a box of actions: FQE's target at each logged next state is the mean of Q
    /// over this many draws of the policy's action there, each initial state's value the
    /// mean over this many first actions, and BVFT's next-state value the same. One draw
    /// keeps them unbiased; more lower their variance. A deterministic actor takes one.
    /// Each draw costs FQE one more network evaluation per training target and the
    /// rollouts one more start per initial state.
    #[arg(long, value_name = "K")]
    action_samples: Option<usize>,
    /// Members per ensemble.
    #[arg(long, default_value_t = 5)]
    members: usize,
    /// Master seed every random stream derives from.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// FQE step budget per member (the paper's: 75000).
    #[arg(long, default_value_t = 75_000)]
    fqe_steps: usize,
    /// FQE's stopping tolerance, per unit of the log's mean |reward|.
    ///
    /// The tolerance on the moving mean of the held-out TD error, scaled by the log's mean
    /// |reward| (so a log whose rewards are 100 times larger stops alike).
    #[arg(long, default_value_t = 0.001)]
    fqe_tol: f64,
    /// Which checked network each FQE member keeps (docs/method.md §6).
    ///
    /// relative_within:<f> (the default,
    /// f = 1.15): the latest check whose TD, relative to the mean |Q| the network predicts
    /// on the same transitions, is at most f times the lowest relative TD so far.
    /// lowest_td: the lowest held-out TD (the rule before this option; it favours early
    /// networks that have not yet propagated long-horizon values). relative_td: the lowest
    /// relative TD. last: the network at the stop. within:<f>: the latest check with a TD
    /// at most f times the lowest so far. A member whose TD diverged keeps its lowest-TD
    /// network from before the divergence, whatever the rule (docs/method.md §6, §14).
    #[arg(long, default_value = "relative_within:1.15", value_parser = parse_from_str::<KeepRule>)]
    fqe_keep: KeepRule,
    /// Model-based step budget per net (the paper's: 50000).
    #[arg(long, default_value_t = 50_000)]
    mbe_steps: usize,
    /// Size of SSW's reference set.
    ///
    /// Logged (state, action) pairs drawn from FQE's training split; SSW's instability of
    /// each method at a query is its spread's quantile among the spreads here. Each costs
    /// every model-based member a rollout.
    #[arg(long, default_value_t = 1000)]
    reference: usize,
    /// SSWPR's partial-rollout horizon k.
    #[arg(long, default_value_t = 5)]
    k: usize,
    /// How the model-based method predicts rewards.
    ///
    /// termination-aware ties the reward of a step that ends the episode to predicted
    /// ends (one net for steps into the goal or termination regions, or logged
    /// terminations under a learned rule; one for all other steps); state-action is the
    /// paper's single (s, a) net.
    #[arg(long, value_enum, default_value_t = RewardModel::TerminationAware)]
    reward_model: RewardModel,
    /// How model rollouts end besides the horizon (docs/termination.md).
    ///
    /// declared: the spec's rule (goal,
    /// terminate_outside, terminate_inside). learned: each model-based member fits a
    /// classifier of "this step terminated" on its training split of the log (the spec's
    /// rule ignored). none: only the horizon. Default: declared if the spec has a rule,
    /// else learned if the log has terminations, else none.
    #[arg(long, value_enum)]
    termination: Option<Termination>,
    /// Logged transitions BVFT scores its candidates on (0 leaves BVFT out).
    ///
    /// Every FQE and model-based member, and both medians, are scored on a seeded
    /// subsample of the log. BVFT reports the candidate the
    /// data support best and its value. Each transition costs every model-based member
    /// two rollouts or more; 0 leaves BVFT out.
    #[arg(long, default_value_t = 500)]
    bvft_transitions: usize,
    /// What makes ensemble members differ (bootstrap also runs OPERA).
    ///
    /// Their random initialization alone (the paper's), or also a bootstrap resample of
    /// the log's episodes per member. With
    /// bootstrap, OPERA (docs/method.md §15) weighs FQE and MB by a bootstrap estimate of
    /// their errors: each member is one estimator on one resample, each median the
    /// full-data estimate (so more members give OPERA more resamples). Needs a policy that
    /// acts in any state.
    #[arg(long, value_enum, default_value_t = Perturbation::Init)]
    perturbation: Perturbation,
    /// The most initial states the policy's value is computed over.
    ///
    /// A log with more episodes has its value computed, by every method, over a seeded
    /// subsample of this many initial states (each costs every model-based member
    /// rollouts); FQE's value over all of them is printed beside it. docs/performance.md
    /// measures what a larger number costs and how far the subsample's value moves.
    #[arg(long, default_value_t = ssw::evaluate::DEFAULT_VALUE_STATES)]
    value_states: usize,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// The precision of the estimators' networks.
    ///
    /// Training and model rollouts; the log, the policy and the combinations stay f64.
    #[arg(long, value_enum, default_value_t = Precision::F64)]
    precision: Precision,
}

/// Checks every input, fits, writes `evaluation.json` and prints the summary.
pub fn run(args: EvaluateArgs) -> Result<ExitCode, Error> {
    let out_file = args.out.join("evaluation.json");
    if args.out.exists() && !args.force {
        return Err(Error::input(
            args.out.display().to_string(),
            "the output directory exists; pass --force to replace its evaluation.json \
             (other files there are left alone)",
        ));
    }
    super::install_threads(args.threads)?;
    let config = config_of(&args).check()?;
    let progress = Progress::new();
    let bars = Bars::new(&progress);
    bars.stage("reading and checking the inputs", 1);
    let read = read_inputs(&args)?;
    bars.advance();
    progress.stage(&format!(
        "evaluating {} on {} ({} transitions)",
        read.policy_name,
        args.data.display(),
        read.log.transitions()
    ));
    let (task, policy) = (&read.task, &read.policy);
    let of = |warnings| (task, policy, warnings);
    let result = match read.log {
        KindOfLog::Discrete(log, queries) => {
            evaluate_kind(of(read.warnings), (log, &queries), &config, &bars)?
        }
        KindOfLog::Box(log, queries) => {
            evaluate_kind(of(read.warnings), (log, &queries), &config, &bars)?
        }
    };
    bars.finish();
    ssw::artifact::save_json(&out_file, &result)?;
    print!("{}", summary(&result));
    if let Some(t) = traffic(&read.policy) {
        println!("{t}");
    }
    println!("\nwrote {}", out_file.display());
    Ok(ExitCode::SUCCESS)
}

/// [`evaluate`] on a log and queries of either kind of action.
fn evaluate_kind<C: EvaluatedActions>(
    (task, policy, warnings): (&UserTask, &EvalPolicy, Vec<String>),
    (log, queries): (Log<C>, &QuerySet<C>),
    config: &ssw::checked::Checked<EvaluateConfig>,
    progress: &dyn ssw::progress::Progress,
) -> Result<Evaluation, Error> {
    let inputs = EvaluateInputs {
        task,
        log,
        policy,
        queries,
        warnings,
    };
    evaluate(inputs, config, progress)
}

/// The log and the queries, of the spec's kind of action.
enum KindOfLog {
    /// Discrete actions.
    Discrete(Log, QuerySet),
    /// A box of continuous actions.
    Box(Log<States>, QuerySet<States>),
}

impl KindOfLog {
    fn transitions(&self) -> usize {
        match self {
            KindOfLog::Discrete(log, _) => log.data.len(),
            KindOfLog::Box(log, _) => log.data.len(),
        }
    }
}

/// Everything `ssw evaluate` reads, checked.
struct ReadInputs {
    task: UserTask,
    log: KindOfLog,
    warnings: Vec<String>,
    policy: EvalPolicy,
    policy_name: String,
}

/// Reads and checks the spec, the log (its warnings and notes on standard error), the
/// policy and the queries.
fn read_inputs(args: &EvaluateArgs) -> Result<ReadInputs, Error> {
    let spec = TaskSpec::load(&args.spec)?;
    let task = UserTask::new(spec, &args.spec.display().to_string())?;
    let (log, report) = match task.action_space() {
        ActionSpace::Discrete(n_actions) => {
            if args.clamp_actions {
                return Err(Error::config(
                    "clamp-actions",
                    "the spec's actions are discrete (n_actions): there are no bounds to \
                     clamp logged actions into",
                ));
            }
            let mut log = Log::load(&args.data, *n_actions)?;
            let report = log.check(&task, args.clamp_states)?;
            let queries = match &args.queries {
                Some(path) => load_queries(path, &task)?,
                None => QuerySet::new(task.state_dim()),
            };
            (KindOfLog::Discrete(log, queries), report)
        }
        ActionSpace::Box(bounds) => {
            let mut log = Log::load_continuous(&args.data, bounds.dim())?;
            let report = log.check_clamping(&task, args.clamp_states, args.clamp_actions)?;
            let queries = match &args.queries {
                Some(path) => load_box_queries(path, &task)?,
                None => QuerySet::new_box(task.state_dim(), bounds.dim()),
            };
            (KindOfLog::Box(log, queries), report)
        }
    };
    for w in &report.warnings {
        eprintln!("warning: {w}");
    }
    let ends = &report.ends;
    if ends.done_at_horizon_read_as_truncated > 0 {
        eprintln!(
            "note: {} episode(s) end with done at the horizon on a task without a time feature: \
             read as the time limit's cut (truncated), not a termination",
            ends.done_at_horizon_read_as_truncated
        );
    }
    let (policy, policy_name) = policy_of(args, &task)?;
    Ok(ReadInputs {
        task,
        log,
        warnings: report.warnings,
        policy,
        policy_name,
    })
}

/// The evaluation's settings from the arguments.
fn config_of(args: &EvaluateArgs) -> EvaluateConfig {
    EvaluateConfig {
        members: args.members,
        seed: args.seed,
        fqe: FqeConfig {
            max_steps: args.fqe_steps,
            tol: args.fqe_tol,
            keep: args.fqe_keep,
            ..FqeConfig::default()
        },
        mbe: MbeConfig {
            max_steps: args.mbe_steps,
            reward_model: args.reward_model,
            ..MbeConfig::default()
        },
        k: args.k,
        reference: args.reference,
        precision: args.precision,
        termination: args.termination,
        bvft_transitions: args.bvft_transitions,
        perturbation: args.perturbation,
        value_states: args.value_states,
        action_samples: args.action_samples,
        ..EvaluateConfig::default()
    }
}

/// The policy to evaluate, from `--policy` or `--policy-command`, with its name for
/// messages.
fn policy_of(args: &EvaluateArgs, task: &UserTask) -> Result<(EvalPolicy, String), Error> {
    match (&args.policy, &args.policy_command) {
        (Some(path), _) => Ok((load_policy(path, task)?, path.display().to_string())),
        (None, Some(command)) => {
            if !(args.policy_timeout.is_finite() && args.policy_timeout > 0.0) {
                return Err(Error::config(
                    "policy-timeout",
                    "must be a positive number of seconds",
                ));
            }
            let timeout = std::time::Duration::from_secs_f64(args.policy_timeout);
            let program = match task.action_space() {
                ActionSpace::Discrete(n) => ProcessPolicy::start(command, *n, timeout)?,
                ActionSpace::Box(bounds) => {
                    ProcessPolicy::start_continuous(command, bounds.clone(), timeout)?
                }
            };
            Ok((
                EvalPolicy::Program(std::sync::Arc::new(program)),
                format!("`{command}`"),
            ))
        }
        (None, None) => Err(Error::config(
            "policy",
            "give --policy FILE or --policy-command CMD",
        )),
    }
}
