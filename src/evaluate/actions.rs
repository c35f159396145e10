//! What an evaluation does differently for each kind of action: where the policy's
//! actions come from at the initial states and the logged next states, BVFT's
//! next-state queries, how a query's action is reported, and the warnings only one kind
//! can raise. Discrete actions (`Vec<usize>`) take every action the policy can take,
//! weighted by its probability; a box (`States`) takes `K` draws of the policy's action,
//! each of weight `1 / K` (one draw for a deterministic policy), from named streams.

use super::checks::Warning;
use super::prepared_log::PreparedLog;
use crate::data::log::LogActions;
use crate::data::{ActionColumn, ContinuousDataset, Dataset};
use crate::env::{Task, UserTask};
use crate::estimate::bvft::BvftQueries;
use crate::evaluate::EvalPolicy;
use crate::nn::Precision;
use crate::ope::PreparedFqeData;
use crate::ope::fqe::next_action_draws;
use crate::policy::behavior::LoggedActions;
use crate::policy::{ActionDensity, ContinuousPolicy, Policy, PolicyScratch};
use crate::seed::Streams;
use crate::states::{QueryColumn, QuerySet, States};
use crate::{Error, Result, Scalar};

/// Which transitions of `part` end at the horizon by the task's time feature
/// ([`Task::is_time_up`] of the next state): terminal by the task's own rule whatever the
/// log's flags say, as a Gymnasium log flags a time limit's cut `truncated`
/// (docs/method.md §14.22). All `false` for a task without a time feature.
pub(super) fn time_up<A: ActionColumn>(task: &dyn Task, part: &Dataset<A>) -> Vec<bool> {
    (0..part.len())
        .map(|i| task.is_time_up(part.next_state(i)))
        .collect()
}

/// Where an evaluation draws a stochastic continuous policy's actions: `samples` draws
/// per state from the streams `(seed, label/...)`.
#[derive(Clone, Copy, Debug)]
pub struct ActionDraws<'a> {
    /// Draws per state (1 for a deterministic policy).
    pub(super) samples: usize,
    /// The master seed.
    pub(super) seed: u64,
    /// The streams' label.
    pub(super) label: &'a str,
}

impl ActionDraws<'static> {
    /// The one draw per state the action warnings check, from the streams
    /// `(seed, "evaluate/action-checks/...")`.
    pub(super) fn checks(seed: u64) -> Self {
        ActionDraws {
            samples: 1,
            seed,
            label: "evaluate/action-checks",
        }
    }
}

/// How an evaluation's query reports its action: an index, or the action's values.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(untagged)]
pub enum QueryAction {
    /// A discrete action.
    Index(usize),
    /// A continuous action, one value per dimension.
    Values(Vec<Scalar>),
}

impl std::fmt::Display for QueryAction {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // Both forms honour the caller's width and alignment.
        match self {
            QueryAction::Index(a) => std::fmt::Display::fmt(a, f),
            QueryAction::Values(v) => {
                let parts: Vec<String> = v.iter().map(|x| format!("{x:.3}")).collect();
                f.pad(&format!("[{}]", parts.join(",")))
            }
        }
    }
}

/// The queries a policy's value is over: each of some episodes' initial states with the
/// actions the policy takes there, each query's weight (its action's probability, or
/// `1 / K` for one of `K` draws) and the position of its episode among them.
pub struct InitialQueries<C: QueryColumn> {
    /// The queries, each episode's together.
    pub queries: QuerySet<C>,
    /// Per query, its weight; an episode's weights sum to 1.
    pub weights: Vec<Scalar>,
    /// Per query, its episode's position in the episodes asked for.
    pub starts: Vec<usize>,
}

/// The kind-specific steps of an evaluation: implemented for `Vec<usize>` (discrete
/// actions: every action the policy can take, weighted by its probability) and
/// [`States`] (a box: `K` draws of the policy's action, each of weight `1 / K`), and only
/// for them (its methods take the crate's own private types).
pub trait EvaluatedActions: LogActions {
    /// The evaluated policy as one acting in any state, if it is.
    fn acting(policy: &EvalPolicy) -> Option<&Self::Policy>;

    /// The initial-state queries of `episodes` with their weights.
    fn initial_queries(
        log: &PreparedLog<Self>,
        task: &dyn Task,
        policy: &EvalPolicy,
        episodes: &[usize],
        draws: ActionDraws<'_>,
    ) -> Result<InitialQueries<Self>>;

    /// FQE's view of `part` under `policy`: the policy's action probabilities (or a
    /// table's action, or `K` action draws) at the next states.
    fn fqe_data(
        log: &PreparedLog<Self>,
        part: &Dataset<Self>,
        task_policy: (&UserTask, &EvalPolicy),
        precision: Precision,
        draws: ActionDraws<'_>,
    ) -> Result<PreparedFqeData>;

    /// BVFT's queries: `n` logged transitions and their next states under the policy.
    fn bvft_queries(
        data: &Dataset<Self>,
        policy: &Self::Policy,
        n: usize,
        draws: ActionDraws<'_>,
    ) -> Result<BvftQueries<Self>>;

    /// Query `i`'s action as reported.
    fn query_action(set: &QuerySet<Self>, i: usize) -> QueryAction;

    /// The actions of `data` as a behavior model reads them (`n_actions` for discrete
    /// ones).
    fn logged(data: &Dataset<Self>, n_actions: usize) -> LoggedActions<'_>;

    /// The policy's log-probability (for a box, log-density) of each logged action of
    /// `data` at its state, or why the policy has none (an action table, a deterministic
    /// actor, a program answering with actions).
    ///
    /// # Errors
    /// If the policy fails.
    fn logged_log_probs(
        data: &Dataset<Self>,
        policy: &EvalPolicy,
    ) -> Result<std::result::Result<Vec<Scalar>, String>>;

    /// The queries at rows `rows` of `data`: each state with the policy's actions there
    /// and their weights, as [`initial_queries`](Self::initial_queries) forms them (a
    /// box's draws from the streams `draws.label/<row * samples + j>`).
    ///
    /// # Errors
    /// If the policy does not act in any state, or fails.
    fn state_queries(
        data: &Dataset<Self>,
        task: &dyn Task,
        policy: &EvalPolicy,
        rows: &[usize],
        draws: ActionDraws<'_>,
    ) -> Result<InitialQueries<Self>>;

    /// The warnings about the policy's actions at the logged states (none for discrete
    /// actions).
    ///
    /// # Errors
    /// If the policy fails.
    fn action_warnings(
        data: &Dataset<Self>,
        task: &dyn Task,
        policy: &EvalPolicy,
        draws: ActionDraws<'_>,
    ) -> Result<Vec<Warning>>;
}

impl EvaluatedActions for Vec<usize> {
    fn acting(policy: &EvalPolicy) -> Option<&(dyn Policy + 'static)> {
        policy.acting()
    }

    fn initial_queries(
        log: &PreparedLog,
        task: &dyn Task,
        policy: &EvalPolicy,
        episodes: &[usize],
        _: ActionDraws<'_>,
    ) -> Result<InitialQueries<Self>> {
        let n_act = task.n_actions();
        let rows: Vec<usize> = episodes.iter().map(|&e| log.initial_rows[e]).collect();
        let starts = log.data.states.select(&rows);
        let mut queries = QuerySet::new(task.state_dim());
        let (mut weights, mut at) = (Vec::new(), Vec::new());
        match policy.acting() {
            Some(p) => return discrete_queries(&starts, p, n_act),
            None => {
                let t = policy
                    .table()
                    .ok_or_else(|| Error::input("policy", "neither acts nor is an action table"))?;
                for (i, (&e, s)) in episodes.iter().zip(starts.rows()).enumerate() {
                    queries.push(s, t.require(log.original[e], 0, "an initial state")?);
                    weights.push(1.0);
                    at.push(i);
                }
            }
        }
        Ok(InitialQueries {
            queries,
            weights,
            starts: at,
        })
    }

    fn fqe_data(
        log: &PreparedLog,
        part: &Dataset,
        (task, policy): (&UserTask, &EvalPolicy),
        precision: Precision,
        _: ActionDraws<'_>,
    ) -> Result<PreparedFqeData> {
        let scaler = task.scaler()?;
        let n_act = task.n_actions();
        if let Some(p) = policy.acting() {
            return PreparedFqeData::new(precision, part, &scaler, p);
        }
        let t = policy.table().ok_or_else(|| {
            Error::input(
                "policy",
                "a continuous-action policy for a task with discrete actions",
            )
        })?;
        let mut probs = vec![0.0; part.len() * n_act];
        for r in 0..part.len() {
            if !part.terminated[r] {
                let a = t.require(
                    log.original[part.episode[r]],
                    part.t[r] + 1,
                    "the next state of a transition that is not terminal",
                )?;
                probs[r * n_act + a] = 1.0;
            }
        }
        PreparedFqeData::with_next_probabilities(precision, part, &scaler, (n_act, probs))
    }

    fn bvft_queries(
        data: &Dataset,
        policy: &dyn Policy,
        n: usize,
        draws: ActionDraws<'_>,
    ) -> Result<BvftQueries> {
        BvftQueries::new(data, policy, n, (draws.seed, draws.label))
    }

    fn query_action(set: &QuerySet, i: usize) -> QueryAction {
        QueryAction::Index(set.actions[i])
    }

    fn logged(data: &Dataset, n_actions: usize) -> LoggedActions<'_> {
        LoggedActions::Indices(&data.actions, n_actions)
    }

    fn logged_log_probs(
        data: &Dataset,
        policy: &EvalPolicy,
    ) -> Result<std::result::Result<Vec<Scalar>, String>> {
        let Some(p) = policy.acting() else {
            return Ok(Err(NO_TABLE_PROBABILITIES.into()));
        };
        let mut out = Vec::with_capacity(data.len());
        let mut scratch = PolicyScratch::default();
        for start in (0..data.len()).step_by(DENSITY_BLOCK) {
            let end = data.len().min(start + DENSITY_BLOCK);
            let rows: Vec<usize> = (start..end).collect();
            let states = data.states.select(&rows);
            match p.action_log_probs(states.view(), &data.actions[start..end], &mut scratch)? {
                ActionDensity::Values(v) => out.extend(v),
                ActionDensity::Unavailable(why) => return Ok(Err(why)),
            }
        }
        Ok(Ok(out))
    }

    fn state_queries(
        data: &Dataset,
        task: &dyn Task,
        policy: &EvalPolicy,
        rows: &[usize],
        _: ActionDraws<'_>,
    ) -> Result<InitialQueries<Self>> {
        let p = policy
            .acting()
            .ok_or_else(|| Error::input("policy", NO_TABLE_PROBABILITIES))?;
        discrete_queries(&data.states.select(rows), p, task.n_actions())
    }

    fn action_warnings(
        _: &Dataset,
        _: &dyn Task,
        _: &EvalPolicy,
        _: ActionDraws<'_>,
    ) -> Result<Vec<Warning>> {
        Ok(Vec::new())
    }
}

/// Why an action table gives the importance-sampling family nothing.
const NO_TABLE_PROBABILITIES: &str = "an action table names one action per logged state, not \
     the policy's probabilities: the importance-sampling family needs a network or a policy \
     command";

/// Logged rows asked of a policy at once for their probabilities or densities.
const DENSITY_BLOCK: usize = 4096;

/// Each of `states` with every action `p` takes there (probability above 0), weighted by
/// that probability.
fn discrete_queries(
    states: &States,
    p: &dyn Policy,
    n_act: usize,
) -> Result<InitialQueries<Vec<usize>>> {
    let mut queries = QuerySet::new(states.width());
    let (mut weights, mut at) = (Vec::new(), Vec::new());
    let mut probs = vec![0.0; states.len() * n_act];
    p.probabilities(states.view(), &mut PolicyScratch::default(), &mut probs)?;
    for (i, s) in states.rows().enumerate() {
        for a in 0..n_act {
            if probs[i * n_act + a] > 0.0 {
                queries.push(s, a);
                weights.push(probs[i * n_act + a]);
                at.push(i);
            }
        }
    }
    Ok(InitialQueries {
        queries,
        weights,
        starts: at,
    })
}

/// Each of `states` with `draws.samples` of `p`'s actions there, each of weight `1 / K`
/// (state `i`'s draws from the streams of `ids[i]`).
fn box_queries(
    p: &dyn ContinuousPolicy,
    states: &States,
    ids: &[usize],
    draws: ActionDraws<'_>,
) -> Result<InitialQueries<States>> {
    let k = draws.samples.max(1);
    let actions = draw_actions(p, states, ids, draws)?;
    let mut queries = QuerySet::new_box(states.width(), p.action_dim());
    for (r, a) in actions.rows().enumerate() {
        queries.push_box(states.row(r / k), a);
    }
    Ok(InitialQueries {
        queries,
        weights: vec![1.0 / k as Scalar; actions.len()],
        starts: (0..actions.len()).map(|r| r / k).collect(),
    })
}

/// The continuous policy of `policy`, or an error saying the task needs one.
fn continuous(policy: &EvalPolicy) -> Result<&dyn ContinuousPolicy> {
    policy.continuous().ok_or_else(|| {
        Error::input(
            "policy",
            "the task's actions are a box: the policy must be an actor (.npz or JSON) or a \
             policy command started for continuous actions",
        )
    })
}

/// `draws.samples` of `policy`'s actions at each of `states` (row `i * samples + j` is
/// state `i`'s draw `j`, from the stream `draws.label/<ids[i] * samples + j>`).
fn draw_actions(
    policy: &dyn ContinuousPolicy,
    states: &States,
    ids: &[usize],
    draws: ActionDraws<'_>,
) -> Result<States> {
    let k = draws.samples.max(1);
    let streams = Streams::new(draws.seed, draws.label);
    let shape = (states.len(), states.width());
    crate::policy::draw_actions(
        policy,
        shape,
        |i| states.row(i),
        k,
        |r| streams.item(ids[r / k] * k + r % k),
    )
}

impl EvaluatedActions for States {
    fn acting(policy: &EvalPolicy) -> Option<&(dyn ContinuousPolicy + 'static)> {
        policy.continuous()
    }

    fn initial_queries(
        log: &PreparedLog<States>,
        task: &dyn Task,
        policy: &EvalPolicy,
        episodes: &[usize],
        draws: ActionDraws<'_>,
    ) -> Result<InitialQueries<Self>> {
        let p = continuous(policy)?;
        let rows: Vec<usize> = episodes.iter().map(|&e| log.initial_rows[e]).collect();
        let starts = log.data.states.select(&rows);
        debug_assert_eq!(starts.width(), task.state_dim());
        box_queries(p, &starts, episodes, draws)
    }

    fn fqe_data(
        _: &PreparedLog<States>,
        part: &ContinuousDataset,
        (task, policy): (&UserTask, &EvalPolicy),
        precision: Precision,
        draws: ActionDraws<'_>,
    ) -> Result<PreparedFqeData> {
        let p = continuous(policy)?;
        let bounds = task
            .action_space()
            .as_box()
            .ok_or_else(|| Error::input("FQE data", "vector actions need a box action space"))?;
        let k = draws.samples.max(1);
        let next = next_action_draws(part, p, k, Streams::new(draws.seed, draws.label))?;
        PreparedFqeData::continuous(precision, part, &task.scaler()?, (bounds, &next, k))
    }

    fn bvft_queries(
        data: &ContinuousDataset,
        policy: &dyn ContinuousPolicy,
        n: usize,
        draws: ActionDraws<'_>,
    ) -> Result<BvftQueries<States>> {
        BvftQueries::new_continuous(data, policy, (n, draws.samples), (draws.seed, draws.label))
    }

    fn query_action(set: &QuerySet<States>, i: usize) -> QueryAction {
        QueryAction::Values(set.actions.row(i).to_vec())
    }

    fn logged(data: &ContinuousDataset, _: usize) -> LoggedActions<'_> {
        LoggedActions::Vectors(&data.actions)
    }

    fn logged_log_probs(
        data: &ContinuousDataset,
        policy: &EvalPolicy,
    ) -> Result<std::result::Result<Vec<Scalar>, String>> {
        let p = continuous(policy)?;
        let k = p.action_dim();
        let mut out = Vec::with_capacity(data.len());
        let mut scratch = PolicyScratch::default();
        for start in (0..data.len()).step_by(DENSITY_BLOCK) {
            let end = data.len().min(start + DENSITY_BLOCK);
            let rows: Vec<usize> = (start..end).collect();
            let states = data.states.select(&rows);
            let actions = &data.actions.as_slice()[start * k..end * k];
            match p.log_density(states.view(), actions, &mut scratch)? {
                ActionDensity::Values(v) => out.extend(v),
                ActionDensity::Unavailable(why) => return Ok(Err(why)),
            }
        }
        Ok(Ok(out))
    }

    fn state_queries(
        data: &ContinuousDataset,
        _: &dyn Task,
        policy: &EvalPolicy,
        rows: &[usize],
        draws: ActionDraws<'_>,
    ) -> Result<InitialQueries<Self>> {
        box_queries(continuous(policy)?, &data.states.select(rows), rows, draws)
    }

    fn action_warnings(
        data: &ContinuousDataset,
        task: &dyn Task,
        policy: &EvalPolicy,
        draws: ActionDraws<'_>,
    ) -> Result<Vec<Warning>> {
        let p = continuous(policy)?;
        let Some(bounds) = task.action_space().as_box() else {
            return Ok(Vec::new());
        };
        let rows = super::support::spaced(data.len(), ACTION_CHECK_STATES);
        let states = data.states.select(&rows);
        let actions = draw_actions(
            p,
            &states,
            &rows,
            ActionDraws {
                samples: 1,
                ..draws
            },
        )?;
        let support = super::support::action_support(&data.states, &data.actions, &rows, &actions);
        let pre_squash = p.pre_squash(states.view(), &mut PolicyScratch::default());
        Ok(super::checks::continuous_action_warnings(
            support.as_ref(),
            (pre_squash.as_deref(), bounds.dim()),
        ))
    }
}

/// The most logged states the policy's actions are checked at.
const ACTION_CHECK_STATES: usize = 2000;
