//! `ssw evaluate`'s arguments and the reading of its inputs: the spec, the log and the
//! queries of the spec's kind of action, each with its SHA-256, and the candidate
//! policies by name.

use std::path::PathBuf;

use clap::Args;
use ssw::Error;
use ssw::env::UserTask;
use ssw::evaluate::candidates::{
    NamedPolicy, check_names, parse_policy_list, policy_command_arg, policy_file_arg,
};
use ssw::evaluate::inputs::InputFiles;
pub(super) use ssw::evaluate::inputs::{KindOfLog, ReadInputs, describe, policy_record};
use ssw::evaluate::{EvalPolicy, EvaluateConfig};
use ssw::nn::Precision;
use ssw::ope::{
    FqeConfig, FqeFloor, FqeTime, KeepRule, MbeConfig, Perturbation, RewardModel, Termination,
};
use ssw::policy::behavior::BehaviorSource;

use super::parse_from_str;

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
    pub(super) data: PathBuf,
    /// A policy to evaluate: network JSON, PyTorch/JAX .npz, or an action-table CSV.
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
    /// docs/continuous.md for the export lines. Repeat it (with --policy-command and
    /// --policies too) to compare candidates on one log: NAME=FILE names one (else the
    /// file's stem); see --policies for what several policies write.
    #[arg(long, value_name = "[NAME=]FILE")]
    pub(super) policy: Vec<String>,
    /// A policy as any program (instead of a file), quoted as in a shell.
    ///
    /// "PROGRAM ARGS...", split into words as a shell splits them (quote a path with a
    /// space), started once. Per batch of states ssw writes one JSON line
    /// {"batch": N, "states": [[s0, s1, ..], ..]} to its standard input and reads one line
    /// back: {"actions": [a, ..]} or {"probabilities": [[p0, p1, ..], ..]} (see
    /// docs/inputs.md). For a box of actions the request also carries "seeds": [..], one
    /// per state, and the answer is {"actions": [[a0, ..], ..]}, one vector per state
    /// within the bounds; a stochastic program seeds each state's draw with its seed, so
    /// its actions depend only on --seed. A program that exits, answers wrongly or stays
    /// silent past --policy-timeout stops that policy's evaluation with an error naming
    /// the batch. Repeatable; NAME=COMMAND names one (else command1, command2, ...).
    #[arg(long, value_name = "[NAME=]COMMAND")]
    pub(super) policy_command: Vec<String>,
    /// A file listing candidate policies, one per line.
    ///
    /// Lines `policy NAME=FILE` or `policy-command NAME=COMMAND` (# starts a comment;
    /// relative files are read from the list's directory), after any --policy and
    /// --policy-command. With more than one policy (or any named one), the model-based
    /// members are fitted once and shared (they do not depend on the policy), FQE and
    /// the rollouts run per policy, and OUT gets policies/NAME/evaluation.json (and
    /// summary.txt) per policy and selection.json, selection.csv and selection.svg: every
    /// method's value per policy with its interval (with --perturbation bootstrap), each
    /// method's ranking and SSW's pick by estimate and by lower bound. A policy that
    /// fails is reported by name and the others' evaluations are kept; the same command
    /// again resumes, evaluating only the policies without an evaluation.
    #[arg(long, value_name = "FILE")]
    pub(super) policies: Option<PathBuf>,
    /// The candidates' true values: a JSON object of policy name to value.
    ///
    /// From simulation or online runs. selection.json and the printed table then give,
    /// per method, DOPE's metrics with intervals over resampled policies: absolute error
    /// normalised by the range of true values, Spearman rank correlation, regret@1 and
    /// regret@K (--top-k), normalised the same way (docs/method.md §19).
    #[arg(long, value_name = "FILE")]
    pub(super) truth: Option<PathBuf>,
    /// The K of regret@K with --truth.
    #[arg(long, default_value_t = 3, value_name = "K")]
    pub(super) top_k: usize,
    /// The method the pick and the recommended interval are by (FQE, MB, AVG, SSW, SSWPR,
    /// PSSW, OPERA or BVFT).
    ///
    /// By default the first of OPERA, PSSW, SSW and FQE with a value for every policy,
    /// the order the benchmark's errors and regrets gave (docs/benchmark.md). The
    /// recommended interval is that method's interval widened to hold FQE's and MB's. A
    /// method without a value for every policy (OPERA without --perturbation bootstrap)
    /// falls back to the default order, and the selection says so.
    #[arg(long, value_name = "METHOD", value_parser = parse_from_str::<ssw::estimate::Method>)]
    pub(super) pick_method: Option<ssw::estimate::Method>,
    /// The nominal two-sided level of the value intervals.
    ///
    /// With --perturbation bootstrap each member is a refit on a resample of the log's
    /// episodes; a method's interval is its estimate plus or minus Student's t quantile
    /// times the refits' spread (docs/method.md §18). More members, more refits.
    #[arg(long, default_value_t = ssw::evaluate::DEFAULT_INTERVAL_LEVEL, value_name = "LEVEL")]
    pub(super) interval_level: f64,
    /// Seconds to wait for each answer of --policy-command.
    #[arg(long, default_value_t = 30.0)]
    pub(super) policy_timeout: f64,
    /// The task spec (JSON): discount, horizon, actions, state bounds, termination rule.
    ///
    /// Fields: gamma, horizon, n_actions (or action_low and action_high: a box of
    /// continuous actions, one bound pair per dimension), lower, upper, optional
    /// time_feature and
    /// the declared termination rule: a goal box, terminate_outside (the box an episode
    /// ends on leaving), terminate_inside (boxes it ends on entering). See docs/inputs.md.
    #[arg(long)]
    pub(super) spec: PathBuf,
    /// Optional (state, action) queries: CSV with header s0,...,s{d-1},action (or
    /// a0,...,a{k-1} for a box of actions).
    #[arg(long)]
    pub(super) queries: Option<PathBuf>,
    /// Output directory (must not exist unless --force); gets evaluation.json.
    #[arg(long, default_value = "evaluation")]
    pub(super) out: PathBuf,
    /// Write into an existing output directory, replacing its evaluation.json.
    #[arg(long)]
    pub(super) force: bool,
    /// Clamp logged states outside the spec's bounds (with a warning) instead of failing.
    #[arg(long)]
    pub(super) clamp_states: bool,
    /// Clamp logged continuous actions outside the spec's action bounds (with a warning)
    /// instead of failing.
    #[arg(long)]
    pub(super) clamp_actions: bool,
    /// Draws of a stochastic continuous policy's action per state [default: 1].
    ///
    /// For a box of actions: FQE's target at each logged next state is the mean of Q
    /// over this many draws of the policy's action there, each initial state's value the
    /// mean over this many first actions, and BVFT's next-state value the same. One draw
    /// keeps them unbiased; more lower their variance. A deterministic actor takes one.
    /// Each draw costs FQE one more network evaluation per training target and the
    /// rollouts one more start per initial state.
    #[arg(long, value_name = "K")]
    pub(super) action_samples: Option<usize>,
    /// Members per ensemble.
    #[arg(long, default_value_t = 5)]
    pub(super) members: usize,
    /// Master seed every random stream derives from.
    #[arg(long, default_value_t = 0)]
    pub(super) seed: u64,
    /// FQE step budget per member (the paper's: 75000).
    #[arg(long, default_value_t = 75_000)]
    pub(super) fqe_steps: usize,
    /// FQE's stopping tolerance, per unit of the log's mean |reward|.
    ///
    /// The tolerance on the moving mean of the held-out TD error, scaled by the log's mean
    /// |reward| (so a log whose rewards are 100 times larger stops alike).
    #[arg(long, default_value_t = 0.001)]
    pub(super) fqe_tol: f64,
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
    pub(super) fqe_keep: KeepRule,
    /// FQE's propagation floor (docs/method.md §14.23).
    ///
    /// horizon (the default): no member stops, or keeps a network, before its target net
    /// has been synced once per step of the effective horizon, min(horizon, log 0.01 /
    /// log gamma) syncs (459 at gamma 0.99: 45,900 steps), capped at --fqe-steps; a Q
    /// stopped earlier misses the rewards beyond that many steps. off: the paper's
    /// stopping and keep rules alone.
    #[arg(long, default_value = "horizon", value_parser = parse_from_str::<FqeFloor>)]
    pub(super) fqe_floor: FqeFloor,
    /// Whether FQE reads the step where the state does not count steps (docs/method.md
    /// §14.24).
    ///
    /// A task without a time_feature whose time limit cuts off a part of the value: a Q
    /// of the state alone bootstraps through the cut and estimates the value of going
    /// on. With the step as one more input (each logged transition's t; every query read
    /// at t = 0, a fresh start, as model rollouts run), the target ends at the horizon.
    /// auto (the default): where more than 1% of a discounted value lies past the
    /// horizon (gamma^horizon > 0.01: a horizon under 459 steps at gamma 0.99). on:
    /// wherever the state has no time feature. off: the state alone.
    #[arg(long, default_value = "auto", value_parser = parse_from_str::<FqeTime>)]
    pub(super) fqe_time: FqeTime,
    /// Where importance sampling's behavior propensities come from (docs/method.md §20).
    ///
    /// A log may carry them (a behavior_prob, behavior_log_prob or pscore column;
    /// docs/inputs.md). estimate (the default): otherwise fit a behavior model to the log
    /// (a softmax network over discrete actions, a Gaussian with a state-dependent mean
    /// and spread for a box) once, shared by every candidate, its held-out likelihood
    /// in evaluation.json. log-only: without propensities in the log, no importance
    /// sampling.
    #[arg(long, value_enum, default_value_t = BehaviorSource::Estimate)]
    pub(super) behavior: BehaviorSource,
    /// Clip every per-step importance ratio at this value (default: no clipping).
    ///
    /// Trades the importance-sampling family's bias for variance where a few logged
    /// steps carry huge ratios; evaluation.json's importance.clipped_steps counts them.
    #[arg(long)]
    pub(super) is_clip: Option<f64>,
    /// Model-based step budget per net (the paper's: 50000).
    #[arg(long, default_value_t = 50_000)]
    pub(super) mbe_steps: usize,
    /// Size of SSW's reference set.
    ///
    /// Logged (state, action) pairs drawn from FQE's training split; SSW's instability of
    /// each method at a query is its spread's quantile among the spreads here. Each costs
    /// every model-based member a rollout.
    #[arg(long, default_value_t = 1000)]
    pub(super) reference: usize,
    /// SSWPR's partial-rollout horizon k.
    #[arg(long, default_value_t = 5)]
    pub(super) k: usize,
    /// How the model-based method predicts rewards.
    ///
    /// termination-aware ties the reward of a step that ends the episode to predicted
    /// ends (one net for steps into the goal or termination regions, or logged
    /// terminations under a learned rule; one for all other steps); state-action is the
    /// paper's single (s, a) net.
    #[arg(long, value_enum, default_value_t = RewardModel::TerminationAware)]
    pub(super) reward_model: RewardModel,
    /// How model rollouts end besides the horizon (docs/termination.md).
    ///
    /// declared: the spec's rule (goal,
    /// terminate_outside, terminate_inside). learned: each model-based member fits a
    /// classifier of "this step terminated" on its training split of the log (the spec's
    /// rule ignored). none: only the horizon. Default: declared if the spec has a rule,
    /// else learned if the log has terminations, else none.
    #[arg(long, value_enum)]
    pub(super) termination: Option<Termination>,
    /// Logged transitions BVFT scores its candidates on (0 leaves BVFT out).
    ///
    /// Every FQE and model-based member, and both medians, are scored on a seeded
    /// subsample of the log. BVFT reports the candidate the
    /// data support best and its value. Each transition costs every model-based member
    /// two rollouts or more; 0 leaves BVFT out.
    #[arg(long, default_value_t = 500)]
    pub(super) bvft_transitions: usize,
    /// What makes ensemble members differ (bootstrap gives intervals and runs OPERA).
    ///
    /// Their random initialization alone (the paper's), or also a bootstrap resample of
    /// the log's episodes per member. With bootstrap each member is one refit on one
    /// resample, each median the full-data estimate: every method's value gets an
    /// interval from the refits (--interval-level, docs/method.md §18), and OPERA
    /// (docs/method.md §15) weighs FQE and MB by a bootstrap estimate of their errors (so
    /// more members give more refits). Needs a policy that acts in any state.
    #[arg(long, value_enum, default_value_t = Perturbation::Init)]
    pub(super) perturbation: Perturbation,
    /// The most initial states the policy's value is computed over.
    ///
    /// A log with more episodes has its value computed, by every method, over a seeded
    /// subsample of this many initial states (each costs every model-based member
    /// rollouts); FQE's value over all of them is printed beside it. docs/performance.md
    /// measures what a larger number costs and how far the subsample's value moves.
    #[arg(long, default_value_t = ssw::evaluate::DEFAULT_VALUE_STATES)]
    pub(super) value_states: usize,
    /// The most held-out transitions the model-based nets' early stopping reads.
    ///
    /// Each model net checks its validation loss every 1000 steps over the model split's
    /// validation episodes (a tenth of the log); a split holding more is checked on a
    /// seeded subsample of its episodes this large, recorded as `model_checks` in
    /// evaluation.json. docs/performance.md measures what it saves on a million
    /// transitions and how far the values move.
    #[arg(long, default_value_t = ssw::evaluate::DEFAULT_MODEL_CHECK_TRANSITIONS)]
    pub(super) model_check_transitions: usize,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub(super) threads: Option<usize>,
    /// The precision of the estimators' networks.
    ///
    /// Training and model rollouts; the log, the policy and the combinations stay f64.
    #[arg(long, value_enum, default_value_t = Precision::F64)]
    pub(super) precision: Precision,
}

/// Where the arguments' inputs are, and how the log is read.
pub(super) fn input_files(args: &EvaluateArgs) -> InputFiles {
    InputFiles {
        data: args.data.clone(),
        spec: args.spec.clone(),
        queries: args.queries.clone(),
        clamp_states: args.clamp_states,
        clamp_actions: args.clamp_actions,
    }
}

/// Reads and checks the spec, the log and the queries, printing the log's warnings and
/// notes on standard error.
pub(super) fn read_inputs(args: &EvaluateArgs) -> Result<ReadInputs, Error> {
    let read = input_files(args).read()?;
    for w in &read.warnings {
        eprintln!("warning: {w}");
    }
    for n in &read.notes {
        eprintln!("note: {n}");
    }
    Ok(read)
}

/// Every candidate policy of the arguments, in order: --policy, --policy-command, then
/// the --policies list; at least one, with distinct valid names.
pub(super) fn candidates_of(args: &EvaluateArgs) -> Result<Vec<NamedPolicy>, Error> {
    let mut all: Vec<NamedPolicy> = args.policy.iter().map(|p| policy_file_arg(p)).collect();
    all.extend(
        args.policy_command
            .iter()
            .enumerate()
            .map(|(i, c)| policy_command_arg(c, i + 1)),
    );
    if let Some(list) = &args.policies {
        let text = std::fs::read_to_string(list).map_err(|source| Error::Io {
            path: list.clone(),
            source,
        })?;
        let base = list.parent().unwrap_or(std::path::Path::new(""));
        all.extend(parse_policy_list(&text, base, &list.display().to_string())?);
    }
    if all.is_empty() {
        return Err(Error::config(
            "policy",
            "give --policy FILE, --policy-command CMD or --policies LIST",
        ));
    }
    check_names(&all)?;
    Ok(all)
}

/// The evaluation's settings from the arguments.
pub(super) fn config_of(args: &EvaluateArgs) -> EvaluateConfig {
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
        interval_level: args.interval_level,
        model_check_transitions: args.model_check_transitions,
        fqe_floor: args.fqe_floor,
        fqe_time: args.fqe_time,
        behavior: args.behavior,
        importance_clip: args.is_clip,
        ..EvaluateConfig::default()
    }
}

/// A candidate policy loaded (a file) or started (a program, with `--policy-timeout`).
pub(super) fn load_candidate(
    args: &EvaluateArgs,
    task: &UserTask,
    candidate: &NamedPolicy,
) -> Result<EvalPolicy, Error> {
    ssw::evaluate::inputs::load_candidate(task, candidate, args.policy_timeout)
}

#[cfg(test)]
mod tests {
    use clap::Parser;
    use ssw::evaluate::options::EvaluateOptions;

    use super::{EvaluateArgs, config_of};

    #[derive(Parser)]
    struct Wrapped {
        #[command(flatten)]
        args: EvaluateArgs,
    }

    fn parsed(extra: &[&str]) -> EvaluateArgs {
        let mut argv = vec!["ssw", "--data", "log.csv", "--spec", "spec.json"];
        argv.extend_from_slice(extra);
        Wrapped::parse_from(argv).args
    }

    /// The Python binding's options (by the CLI's names) give the CLI's settings: at the
    /// defaults, and with every option set as a user would spell it.
    #[test]
    fn the_bindings_options_map_as_the_cli_arguments_do() {
        let args = parsed(&[]);
        let options = EvaluateOptions::default();
        assert_eq!(options.config().unwrap(), config_of(&args));
        assert_eq!(
            (
                options.top_k,
                options.policy_timeout,
                options.interval_level
            ),
            (args.top_k, args.policy_timeout, args.interval_level)
        );
        let args = parsed(&[
            "--members=3",
            "--seed=7",
            "--fqe-steps=900",
            "--fqe-tol=0.01",
            "--fqe-keep=within:1.5",
            "--fqe-floor=off",
            "--fqe-time=on",
            "--behavior=log-only",
            "--is-clip=20",
            "--mbe-steps=400",
            "--reference=50",
            "--k=3",
            "--reward-model=state-action",
            "--termination=learned",
            "--bvft-transitions=0",
            "--perturbation=bootstrap",
            "--value-states=10",
            "--model-check-transitions=99",
            "--precision=f32",
            "--action-samples=4",
            "--interval-level=0.8",
        ]);
        let options = EvaluateOptions::from_json(
            r#"{"members": 3, "seed": 7, "fqe_steps": 900, "fqe_tol": 0.01,
                "fqe_keep": "within:1.5", "fqe_floor": "off", "fqe_time": "on", "behavior": "log-only",
                "is_clip": 20, "mbe_steps": 400, "reference": 50, "k": 3,
                "reward_model": "state-action", "termination": "learned",
                "bvft_transitions": 0, "perturbation": "bootstrap", "value_states": 10,
                "model_check_transitions": 99, "precision": "f32", "action_samples": 4,
                "interval_level": 0.8}"#,
        )
        .unwrap();
        assert_eq!(options.config().unwrap(), config_of(&args));
        let err = EvaluateOptions::from_json(r#"{"membres": 3}"#).unwrap_err();
        assert!(err.to_string().contains("membres"), "{err}");
    }
}
