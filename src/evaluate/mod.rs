//! Evaluating a policy on a user's own logged data: the Q-estimators (FQE and the
//! model-based ensemble, an open set in `q_family`) fitted on the log, combined by SSW
//! and SSWPR through [`crate::estimate`], beside the value estimators (`family`),
//! reported at the log's initial states (the policy's value) and at any given (state,
//! action) queries.
//!
//! The task is a [`UserTask`] read from a spec; the log is a checked [`Log`]; the policy
//! ([`EvalPolicy`]) is a network in the project's JSON format, or a table of the policy's
//! action at each logged state ([`ActionTable`]). A table is enough for FQE (its targets
//! need the policy only at logged next states) but not for the model-based method, whose
//! rollouts visit new states: with a table the model-based estimates (and so MB, AVG,
//! SSW, SSWPR) are skipped and [`Evaluation::skipped`] says why.
//!
//! A task whose actions are a box evaluates an actor (or a policy command answering
//! action vectors) on a log of action vectors the same way: [`evaluate`] is generic over
//! the action kind ([`EvaluatedActions`]), and only where the policy's actions are needed
//! do the two differ (`src/evaluate/actions.rs`).

mod actions;
pub mod aggregate;
mod agreement;
pub mod candidates;
mod checks;
mod combined;
mod config;
mod family;
pub mod figure;
mod fqe;
pub mod importance;
pub mod inputs;
mod intervals;
mod models;
pub mod options;
mod peers;
mod termination;
use self::combined::Combined;
use self::peers::{bvft_report, opera_of};
use self::q_estimates::QEstimates;
use self::q_family::{LogFit, QView, Shared};
use self::termination::{choose_termination, terminated_episodes, termination_report};
use self::value_queries::ValueQueries;
mod prepared_log;
mod q_estimates;
mod q_family;
mod query_results;
use self::query_results::{policy_value, query_results, weight_distributions};
pub mod selection;
pub mod summary;
mod support;
mod value_queries;
pub mod workflow;

use serde::{Deserialize, Serialize};

use self::actions::ActionDraws;
pub use self::actions::{EvaluatedActions, InitialQueries, QueryAction};
pub use self::checks::{Warning, WarningKind};
pub use self::config::{
    DEFAULT_ACTION_SAMPLES, DEFAULT_INTERVAL_LEVEL, DEFAULT_MODEL_CHECK_TRANSITIONS,
    DEFAULT_VALUE_STATES, EVALUATE_ROLLOUT_CHUNK, EvaluateConfig,
};
pub use self::intervals::ValueIntervals;
pub use self::prepared_log::CheckSubsample;
use self::prepared_log::PreparedLog;
pub use self::support::StateSupport;
pub use self::termination::TerminationReport;
use crate::checked::Checked;
use crate::data::ActionColumn;
pub use crate::data::action_table::ActionTable;
use crate::data::log::{EpisodeEnds, Log};
pub use crate::data::policy_file::{EvalPolicy, load_policy, parse_policy};
pub use crate::data::query_file::{
    load_box_queries, load_queries, parse_box_queries, parse_queries,
};
use crate::env::{Task, TaskSpec, UserTask};
pub use crate::estimate::bvft::{BvftReport, CandidateScore};
pub use crate::estimate::opera::OperaReport;
use crate::estimate::stats::{median_sorted, quantile_sorted, sort};
use crate::estimate::{BvftQueries, Method, MethodMap};
use crate::ope::{FqeConfig, Perturbation, RolloutDiagnostics, StopReason, Termination};
use crate::progress::Progress;
use crate::states::{QueryColumn, QuerySet};
use crate::{Error, Result, Scalar};

/// The methods an evaluation estimates every quantity by: FQE, MB, the combinations
/// AVG, SSW, SSWPR and the variant PSSW (OPERA and BVFT report apart, where they run).
pub const METHODS: [Method; 6] = [
    Method::Fqe,
    Method::Mb,
    Method::Avg,
    Method::Ssw,
    Method::Sswpr,
    Method::Pssw,
];

/// Estimates of one quantity by each of [`METHODS`]: FQE always, the others `None` where
/// the model-based method was skipped.
pub type Estimates = MethodMap<Option<Scalar>>;

/// One query's estimates with each Q-estimator's spread and SSW's weights on them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct QueryResult {
    /// The state.
    pub state: Vec<Scalar>,
    /// The action (an index, or a continuous action's values).
    pub action: QueryAction,
    /// Per method.
    pub estimates: Estimates,
    /// Per Q-estimator that ran (FQE, MB), the standard deviation over its members.
    pub spread: MethodMap<Scalar>,
    /// Per Q-estimator, SSW's weight on its median (empty where nothing was combined;
    /// with FQE and MB, MB's is the paper's `alpha`).
    #[serde(default, skip_serializing_if = "MethodMap::is_empty")]
    pub weights: MethodMap<Scalar>,
    /// Per Q-estimator, PSSW's weight on its median (docs/method.md §9.1).
    #[serde(default, skip_serializing_if = "MethodMap::is_empty")]
    pub pssw_weights: MethodMap<Scalar>,
}

/// Quantiles of SSW's weight on one Q-estimator over the queries of a set.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WeightDistribution {
    /// Smallest.
    pub min: Scalar,
    /// 25th percentile.
    pub q25: Scalar,
    /// Median.
    pub median: Scalar,
    /// 75th percentile.
    pub q75: Scalar,
    /// Largest.
    pub max: Scalar,
    /// Mean.
    pub mean: Scalar,
}

impl WeightDistribution {
    fn of(values: &[Scalar]) -> Option<Self> {
        if values.is_empty() {
            return None;
        }
        let mut v = values.to_vec();
        sort(&mut v);
        Some(WeightDistribution {
            min: v[0],
            q25: quantile_sorted(&v, 0.25),
            median: median_sorted(&v),
            q75: quantile_sorted(&v, 0.75),
            max: v[v.len() - 1],
            mean: v.iter().sum::<Scalar>() / v.len() as Scalar,
        })
    }
}

/// Everything an evaluation reports.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    /// The task.
    pub task: TaskSpec,
    /// The settings.
    pub config: EvaluateConfig,
    /// Logged transitions.
    pub transitions: usize,
    /// Logged episodes.
    pub episodes: usize,
    /// The policy's value: the mean over the episodes' initial states of
    /// `sum_a pi(a | s0) Q(s0, a)`, per method.
    pub value: Estimates,
    /// Mean member standard deviation over the initial-state queries, per Q-estimator
    /// that ran.
    pub value_spread: MethodMap<Scalar>,
    /// Each method's interval for the value from the members' bootstrap refits
    /// (docs/method.md §18), under `perturbation` bootstrap.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub value_intervals: Option<ValueIntervals>,
    /// SSW's weight on each Q-estimator over the initial-state queries (empty where
    /// nothing was combined).
    #[serde(default, skip_serializing_if = "MethodMap::is_empty")]
    pub value_weights: MethodMap<WeightDistribution>,
    /// Per initial-state query (a state repeats once per action the policy can take).
    pub initial: Vec<QueryResult>,
    /// Per user query.
    pub queries: Vec<QueryResult>,
    /// SSW's weight on each Q-estimator over the user queries.
    #[serde(default, skip_serializing_if = "MethodMap::is_empty")]
    pub query_weights: MethodMap<WeightDistribution>,
    /// Per FQE member: why and when it stopped.
    pub fqe_stops: Vec<(StopReason, usize)>,
    /// Per model-based member: clamped-reward share, horizon endings, bonuses without
    /// termination and rollout length at the queries.
    pub mb_diagnostics: Vec<RolloutDiagnostics>,
    /// Why a Q-estimator's estimates (the model-based ones) are missing, if they are.
    pub skipped: Option<String>,
    /// How the log's episodes end.
    pub log_ends: EpisodeEnds,
    /// How model rollouts ended, and why that rule.
    pub termination: TerminationReport,
    /// What makes the result likely wrong (and the inputs' warnings, e.g. clamped
    /// states), each with its cause, numbers and remedy.
    pub warnings: Vec<Warning>,
    /// BVFT's choice among the members and medians (docs/method.md §16), when the
    /// policy acts in any state and `bvft_transitions > 0`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bvft: Option<BvftReport>,
    /// OPERA's weights over FQE and MB and the values they give (docs/method.md §15),
    /// with `perturbation` bootstrap and the model-based side run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub opera: Option<OperaReport>,
    /// Which initial states the value is over, when the log has more episodes than
    /// [`EvaluateConfig::value_states`] (absent: all of them).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub value_states: Option<ValueStates>,
    /// How many held-out transitions the model-based nets' checks read, when the model
    /// split's validation episodes held more than
    /// [`EvaluateConfig::model_check_transitions`] (absent: all of them).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model_checks: Option<CheckSubsample>,
    /// How the model rollouts' states from the queries sit against the log's states
    /// (docs/method.md §7, "Rollout states against the log's"): a diagnostic, not a
    /// warning. `None` without model rollouts, and in evaluations written before it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rollout_states: Option<StateSupport>,
    /// The importance-sampling family's weights (docs/method.md §20), when the log
    /// carries the behavior's propensities; its values are in `value`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub importance: Option<importance::ImportanceReport>,
    /// AVG-ALL's and OPERA-ALL's inputs and OPERA-ALL's weights (docs/method.md §20),
    /// beside the importance-sampling family's values; theirs are in `value`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub aggregate: Option<aggregate::AggregateReport>,
    /// The inputs the evaluation read, each with its SHA-256 (filled by the caller that
    /// read them; empty from [`evaluate`] itself).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub inputs: Vec<InputRecord>,
}

/// What part an input plays in an evaluation.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InputRole {
    /// The logged transitions.
    Log,
    /// The task spec.
    Spec,
    /// The (state, action) queries.
    Queries,
    /// A policy file (network, archive, actor or action table).
    Policy,
    /// A policy served by a program: the command line.
    PolicyCommand,
    /// A policy given as a function of the caller's (a Python callable): its label (the
    /// digest is the label's, so a changed function under the same label resumes as the
    /// same policy).
    PolicyCallable,
    /// The policies' true values.
    Truth,
}

/// One input of an evaluation, named by its path (or command line) and its SHA-256.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct InputRecord {
    /// What it is.
    pub role: InputRole,
    /// The path as given, or the command line.
    pub source: String,
    /// SHA-256 of the file's bytes, or of the command line's UTF-8.
    pub sha256: String,
}

impl InputRecord {
    /// The file at `path` in `role`, with its digest.
    ///
    /// # Errors
    /// [`Error::Io`] if the file cannot be read.
    pub fn file(role: InputRole, path: &std::path::Path) -> Result<Self> {
        Ok(InputRecord {
            role,
            source: path.display().to_string(),
            sha256: crate::sha256::file_hex(path)?,
        })
    }

    /// A policy command line, with the digest of its text.
    pub fn command(command: &str) -> Self {
        InputRecord {
            role: InputRole::PolicyCommand,
            source: command.to_string(),
            sha256: crate::sha256::hex(command.as_bytes()),
        }
    }
}

/// The initial states a policy's value is computed over, when they are a subsample of
/// the log's (see [`EvaluateConfig::value_states`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ValueStates {
    /// The log's episodes (and so initial states).
    pub episodes: usize,
    /// The initial states the value is over: a seeded subsample of that many.
    pub used: usize,
    /// FQE's value over the subsample (as in `value`).
    pub fqe_subsample: Scalar,
    /// FQE's value over every initial state: how far the subsample's mean is from the
    /// whole log's, for the one method cheap to evaluate everywhere.
    pub fqe_all: Scalar,
}

/// What every policy's evaluation on one log shares: the prepared log, the rollouts'
/// termination rule, SSW's reference set and each Q-estimator's shared part (the fitted
/// model-based members, when asked for). Fitted once by [`SharedFits::fit`], it serves
/// any number of policies
/// through [`evaluate_policy`], each evaluation equal to [`evaluate`]'s of that policy
/// alone (same seed, same settings): no stream depends on which policies share it.
pub struct SharedFits<C: EvaluatedActions = Vec<usize>> {
    log: PreparedLog<C>,
    log_ends: EpisodeEnds,
    /// Episodes of the log that terminated.
    terminated: usize,
    /// The rule and why.
    termination: (Termination, String),
    reference: QuerySet<C>,
    /// Each Q-estimator's shared part, in their order.
    q_shared: Vec<Shared>,
}

impl<C: EvaluatedActions> std::fmt::Debug for SharedFits<C> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SharedFits")
            .field("transitions", &self.log.data.len())
            .field("episodes", &self.log.episodes())
            .field("termination", &self.termination.0)
            .field("shared", &self.q_shared.iter().flatten().count())
            .finish()
    }
}

impl<C: EvaluatedActions> SharedFits<C> {
    /// Prepares `log` (already [checked](Log::check) against `task`), chooses the
    /// termination rule and fits each Q-estimator's shared part: with `models`, the
    /// model-based members (needed by any policy that acts in any state; an action table
    /// alone does not need them).
    ///
    /// # Errors
    /// If the log is too small to split, the asked-for termination rule does not apply,
    /// or a fit fails (naming the member and the step).
    pub fn fit(
        task: &UserTask,
        log: Log<C>,
        (config, models): (&Checked<EvaluateConfig>, bool),
        progress: &dyn Progress,
    ) -> Result<Self> {
        let config: &EvaluateConfig = config;
        let log_ends = log.ends.clone();
        let log = PreparedLog::new(log, config)?;
        let terminated = terminated_episodes(task, &log.data);
        let termination =
            choose_termination(config.termination, task, (terminated, log.episodes()))?;
        let reference = log
            .train
            .draw(config.reference, config.seed, "evaluate/reference");
        let q_shared = q_estimates::fit_shared(&LogFit {
            task,
            log: &log,
            rule: termination.0,
            config,
            acting: models,
            progress,
        })?;
        Ok(SharedFits {
            log,
            log_ends,
            terminated,
            termination,
            reference,
            q_shared,
        })
    }

    /// Whether a Q-estimator fitted a part every candidate shares (the model-based
    /// members).
    pub fn has_models(&self) -> bool {
        self.q_shared.iter().any(Option::is_some)
    }

    /// The prepared log's transitions.
    pub fn transitions(&self) -> usize {
        self.log.data.len()
    }
}

/// What [`evaluate`] evaluates.
#[derive(Debug)]
pub struct EvaluateInputs<'a, C: QueryColumn = Vec<usize>> {
    /// The user's task.
    pub task: &'a UserTask,
    /// The log, already [checked](Log::check) against `task`.
    pub log: Log<C>,
    /// The policy to evaluate.
    pub policy: &'a EvalPolicy,
    /// The (state, action) queries to estimate besides the policy's value (may be empty).
    pub queries: &'a QuerySet<C>,
    /// Warnings from reading the inputs, carried into the result.
    pub warnings: Vec<String>,
}

/// One policy of [`evaluate_policy`], with its queries and the inputs' warnings.
#[derive(Debug)]
pub struct PolicyInputs<'a, C: QueryColumn = Vec<usize>> {
    /// The policy to evaluate.
    pub policy: &'a EvalPolicy,
    /// The (state, action) queries to estimate besides the policy's value (may be empty).
    pub queries: &'a QuerySet<C>,
    /// Warnings from reading the inputs, carried into the result.
    pub warnings: Vec<String>,
}

/// Evaluates the policy of `inputs` on its log at the log's initial states and at its
/// queries: [`SharedFits::fit`] then [`evaluate_policy`].
///
/// # Errors
/// If the log is too small to split, the policy does not fit the task, or a fit fails
/// (e.g. a non-finite training loss, naming the member and the step).
pub fn evaluate<C: EvaluatedActions>(
    inputs: EvaluateInputs<'_, C>,
    config: &Checked<EvaluateConfig>,
    progress: &dyn Progress,
) -> Result<Evaluation> {
    let EvaluateInputs {
        task,
        log,
        policy,
        queries,
        warnings,
    } = inputs;
    check_policy::<C>(config, policy)?;
    let models = C::acting(policy).is_some();
    let shared = SharedFits::fit(task, log, (config, models), progress)?;
    let inputs = PolicyInputs {
        policy,
        queries,
        warnings,
    };
    evaluate_policy(task, &shared, inputs, config, progress)
}

/// Evaluates one policy on the log of `shared` (fitted with the same `config` and
/// `task`) at the log's initial states and at its queries.
///
/// # Errors
/// If the policy does not fit the task or cannot be evaluated under `config` (see
/// [`check_policy`]), it acts in any state but `shared` holds no model-based members,
/// or an FQE fit fails.
pub fn evaluate_policy<C: EvaluatedActions>(
    task: &UserTask,
    shared: &SharedFits<C>,
    inputs: PolicyInputs<'_, C>,
    config: &Checked<EvaluateConfig>,
    progress: &dyn Progress,
) -> Result<Evaluation> {
    let (policy, config) = (inputs.policy, &**config);
    check_policy::<C>(config, policy)?;
    let (log, terminated) = (&shared.log, shared.terminated);
    let starts = ValueQueries::new(log, task, policy, config)?;
    let (n_init, used) = (starts.queries.len(), starts.episodes);
    let all = starts.followed_by(inputs.queries);
    let every = starts.every.as_ref().map(|(q, _)| q);
    let est = estimates(task, shared, policy, (&all, every), config, progress)?;
    let init_w = &starts.weights[..];
    let bvft = bvft_report(&est, (n_init, init_w), used, log, task)?;
    let results = query_results(&all, &est.q, est.combined.as_ref());
    let (initial, user) = results.split_at(n_init);
    let (mut value, value_spread) = policy_value(initial, init_w, used);
    let importance_refits = est.family.merge(&mut value);
    let fqe_every = est.q.of(Method::Fqe).and_then(|o| o.every.as_ref());
    let value_states = starts.report(&value, fqe_every, log.episodes());
    let opera = opera_of(config, &est.q, &value, (user, init_w, used))?;
    let (intervals, aggregate) = intervals_and_aggregates(
        (config, &starts),
        (&est.q, est.combined.as_ref()),
        (&mut value, opera.as_ref()),
        importance_refits,
    )?;
    let model = est.q.model();
    let termination = termination_report(shared.termination.clone(), model, n_init);
    let warnings = evaluation_warnings(
        (task, config, policy),
        (log, terminated, inputs.warnings),
        (&est, &value, &value_spread),
        (&starts, initial, &termination),
    )?;
    Ok(Evaluation {
        task: task.spec().clone(),
        config: recorded_config(config, task, (termination.rule, policy)),
        transitions: log.data.len(),
        episodes: log.episodes(),
        value,
        value_spread,
        value_intervals: intervals,
        value_weights: weight_distributions(initial),
        initial: initial.to_vec(),
        query_weights: weight_distributions(user),
        queries: user.to_vec(),
        fqe_stops: est.q.fqe_stops(),
        rollout_states: model.and_then(|m| m.rollout_states(log)),
        mb_diagnostics: model.map_or_else(Vec::new, |m| m.diagnostics.clone()),
        skipped: (!est.q.skipped.is_empty()).then(|| est.q.skipped.join("; ")),
        log_ends: shared.log_ends.clone(),
        termination,
        warnings,
        bvft,
        opera,
        value_states,
        model_checks: model.and_then(|m| m.checks),
        importance: est.family.importance(),
        aggregate,
        inputs: Vec::new(),
    })
}

/// Every warning of an evaluation: the inputs' (`from_inputs`), the rollouts' and the
/// results', the policy's actions', the values' (FQE against MB, FQE's propagation) and
/// the value estimators', each naming the methods it concerns.
///
/// # Errors
/// If the policy's actions for the checks fail.
fn evaluation_warnings<C: EvaluatedActions>(
    (task, config, policy): (&UserTask, &EvaluateConfig, &EvalPolicy),
    (log, terminated, from_inputs): (&PreparedLog<C>, usize, Vec<String>),
    (est, value, value_spread): (&EstimatorOutputs<C>, &Estimates, &MethodMap<Scalar>),
    (starts, initial, termination): (&ValueQueries<C>, &[QueryResult], &TerminationReport),
) -> Result<Vec<Warning>> {
    let (init_w, used) = (&starts.weights[..], starts.episodes);
    let mut warnings = checks::all_warnings(
        from_inputs,
        task,
        (&log.data, terminated),
        (termination, initial),
    );
    let checks = ActionDraws::checks(config.seed);
    warnings.extend(C::action_warnings(&log.data, task, policy, checks)?);
    if let Some(fqe) = est.q.of(Method::Fqe) {
        let spreads = (
            value_spread[Method::Fqe],
            value_spread.get(Method::Mb).copied(),
        );
        let from_values = agreement::value_warnings(
            (task, config),
            (value, spreads),
            (&fqe.tuples, est.q.of(Method::Mb).map(|m| &m.tuples)),
            (init_w, used),
            (&est.q.fqe_stops(), termination),
            &warnings,
        );
        warnings.extend(from_values);
    }
    est.family.warn(value, &mut warnings);
    aggregate::concern(&mut warnings, value);
    Ok(warnings)
}

/// Every method's interval (the Q-estimators' and their combinations' from their
/// members, the importance-sampling family's from its `refits`) and the aggregates over
/// every value estimator, whose values go into `value`.
fn intervals_and_aggregates<C: EvaluatedActions>(
    (config, starts): (&EvaluateConfig, &ValueQueries<C>),
    (q, combined): (&QEstimates<C>, Option<&Combined>),
    (value, opera): (&mut Estimates, Option<&OperaReport>),
    refits: Vec<(Method, Vec<Scalar>)>,
) -> Result<(Option<ValueIntervals>, Option<aggregate::AggregateReport>)> {
    let q_refits = intervals::QRefits {
        members: q.members(),
        combined: combined.map(|c| intervals::CombinedRefits {
            weights: &c.weights,
            pssw_weights: &c.pssw_weights,
            sswpr: &c.sswpr_refits,
        }),
    };
    let (mut intervals, mut on_refits) =
        intervals::value_intervals(config, &starts.refit_inputs(), &q_refits, (value, opera));
    if let Some(iv) = intervals.as_mut() {
        iv.add_refits(value, refits.clone());
    }
    on_refits.extend(refits);
    let aggregate = aggregate::aggregate(value, &on_refits, intervals.as_mut())?;
    Ok((intervals, aggregate))
}

/// The configuration an evaluation records: `config` with the task's discount as FQE's
/// and the termination rule the rollouts used.
fn recorded_config(
    config: &EvaluateConfig,
    task: &UserTask,
    (rule, policy): (Termination, &EvalPolicy),
) -> EvaluateConfig {
    let boxed = task.action_space().as_box().is_some();
    EvaluateConfig {
        fqe: FqeConfig {
            gamma: task.spec().gamma,
            ..config.fqe.clone()
        },
        termination: Some(rule),
        action_samples: boxed.then(|| action_samples(config, policy)),
        ..config.clone()
    }
}

/// The draws of a continuous policy's action per state: one for a deterministic policy,
/// else [`EvaluateConfig::action_samples`] or its default.
fn action_samples(config: &EvaluateConfig, policy: &EvalPolicy) -> usize {
    match policy.continuous() {
        Some(p) if !p.is_deterministic() => config.action_samples.unwrap_or(DEFAULT_ACTION_SAMPLES),
        _ => 1,
    }
}

/// An empty query set of the kind and widths of `like`.
fn empty_like<C: ActionColumn>(like: &QuerySet<C>) -> QuerySet<C> {
    QuerySet {
        states: crate::states::States::new(like.states.width()),
        actions: like.actions.empty_like(),
    }
}

/// Whether `policy` can be evaluated under `config`: a bootstrap needs a policy that acts
/// in any state (an action table's actions are keyed by the log's own episodes, which a
/// resample repeats and renumbers). [`evaluate_policy`] checks it; a caller evaluating
/// several policies can check them all before fitting anything.
///
/// # Errors
/// [`Error::InvalidConfig`] naming `perturbation` for an action table under a bootstrap.
pub fn check_policy<C: EvaluatedActions>(
    config: &EvaluateConfig,
    policy: &EvalPolicy,
) -> Result<()> {
    if config.perturbation != Perturbation::Init && C::acting(policy).is_none() {
        return Err(Error::config(
            "perturbation",
            "bootstrap needs a policy that acts in any state (a network or a policy \
             command): an action table answers only at the log's own episodes, which a \
             resample repeats and renumbers",
        ));
    }
    Ok(())
}

/// What the estimators give an evaluation, whatever their precision.
struct EstimatorOutputs<C: EvaluatedActions> {
    /// The Q-estimators' outputs.
    q: QEstimates<C>,
    /// Their combinations, where there are two to combine.
    combined: Option<Combined>,
    /// BVFT's queries, if BVFT runs.
    bvft: Option<BvftQueries<C>>,
    /// The value estimators beside them (the importance-sampling family).
    family: family::FamilyOutputs<C>,
}

/// Runs every estimator for `policy` (networks in `config.precision`) at every query.
fn estimates<C: EvaluatedActions>(
    task: &UserTask,
    shared: &SharedFits<C>,
    policy: &EvalPolicy,
    (all, every): (&QuerySet<C>, Option<&QuerySet<C>>),
    config: &EvaluateConfig,
    progress: &dyn Progress,
) -> Result<EstimatorOutputs<C>> {
    let log = &shared.log;
    let bvft = match C::acting(policy) {
        Some(p) if config.bvft_transitions > 0 => {
            let draws = ActionDraws {
                samples: action_samples(config, policy),
                seed: config.seed,
                label: "evaluate/bvft",
            };
            Some(C::bvft_queries(
                &log.data,
                p,
                config.bvft_transitions,
                draws,
            )?)
        }
        _ => None,
    };
    let view = QView {
        task,
        log,
        policy,
        queries: all,
        every,
        reference: &shared.reference,
        bvft: bvft.as_ref(),
        config,
        progress,
    };
    let q = QEstimates::estimate(&shared.q_shared, &view)?;
    let combined = combined::combine(&q.ran, task, config)?;
    let family = match q.networks() {
        Some(fqe) => family::FamilyOutputs::estimate(&family::CandidateView {
            task,
            log,
            policy,
            fqe,
            config,
            progress,
        })?,
        None => family::FamilyOutputs::none(),
    };
    Ok(EstimatorOutputs {
        q,
        combined,
        bvft,
        family,
    })
}
