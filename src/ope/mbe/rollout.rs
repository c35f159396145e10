//! Model rollouts (docs/method.md §7, §10): every query of a batch rolled out in lockstep
//! under the evaluation policy, one batched forward pass per model per step, recording
//! the first steps of each rollout for SSWPR when asked. Members that differ only in
//! their reward model roll out together ([`shared_rollouts`]).

use faer::MatRef;
use serde::{Deserialize, Serialize};

use super::member::MbeMember;
use super::reward::RewardScratch;
use super::termination::{LearnedTermination, RolloutEnds, TerminationScratch, time_limit_reached};
use super::transition::TransitionModel;
use crate::data::ActionColumn;
use crate::env::Task;
use crate::nn::{Float, Predictor};
use crate::parallel;
use crate::policy::PolicyScratch;
use crate::policy::rollout::retain_by;
use crate::scaling::FeatureScaler;
use crate::seed::{Rng, Streams};
use crate::states::{Queries, QueryColumn, States};
use crate::{Error, Result, Scalar};

/// A batch of model rollouts: from which queries, under which policy, how far to record.
/// Discrete actions unless `C` is [`States`] (a box, with a [`ContinuousPolicy`]).
///
/// [`ContinuousPolicy`]: crate::policy::ContinuousPolicy
pub struct RolloutRequest<'a, C: ActionColumn = Vec<usize>> {
    /// What is known of the task: bounds, time feature, termination rule, horizon.
    pub task: &'a dyn Task,
    /// The policy the rollouts follow after each query's own first action.
    pub policy: &'a C::Policy,
    /// Where the rollouts start: `(s_0, a_0)` per query.
    pub queries: Queries<'a, C>,
    /// Discount.
    pub gamma: Scalar,
    /// Query `i` draws its policy randomness from `streams.item(i)`.
    pub streams: Streams<'a>,
    /// Steps of each rollout to record for SSWPR (0: record nothing).
    pub record: usize,
    /// Queries per lockstep batch: a request of more rolls out in chunks of consecutive
    /// queries, as few as this allows and of equal size (to one query), side by side on
    /// the thread pool (0: one batch, however many). A query's result can differ in its
    /// last bits with the batch it rides in (a batched product sums in an order that
    /// depends on its size), so the chunk is part of the request, never of the thread
    /// count: the reproduction rolls out in one batch, `evaluate` in chunks of
    /// [`EVALUATE_ROLLOUT_CHUNK`](crate::evaluate::EVALUATE_ROLLOUT_CHUNK).
    pub chunk: usize,
    /// Every how many steps the rollouts' live states are kept in
    /// [`ModelRollouts::visited`] (0: none). Keeping them changes no result.
    pub visit_every: usize,
}

impl<C: ActionColumn> Clone for RolloutRequest<'_, C> {
    fn clone(&self) -> Self {
        *self
    }
}

impl<C: ActionColumn> Copy for RolloutRequest<'_, C> {}

impl<C: ActionColumn> std::fmt::Debug for RolloutRequest<'_, C> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RolloutRequest")
            .field("task", &self.task)
            .field("policy", &self.policy)
            .field("queries", &self.queries)
            .field("gamma", &self.gamma)
            .field("streams", &self.streams)
            .field("record", &self.record)
            .field("chunk", &self.chunk)
            .field("visit_every", &self.visit_every)
            .finish()
    }
}

/// The result of rolling a member out from a batch of queries.
#[derive(Clone, Debug, PartialEq)]
pub struct ModelRollouts<C: ActionColumn = Vec<usize>> {
    /// `Q_MB(s_i, a_i)` per query.
    pub q: Vec<Scalar>,
    /// Predicted rewards that were clamped to their model's range.
    pub clamped_rewards: usize,
    /// Predicted rewards in all (steps taken by all rollouts).
    pub predicted_rewards: usize,
    /// Predicted rewards above the data's largest non-goal reward on steps whose
    /// predicted next state is not terminal.
    pub bonus_without_termination: usize,
    /// Rollouts that ended at the horizon (or the step cap) rather than at a goal.
    pub horizon_ends: usize,
    /// Steps each query's rollout took (0 for a terminal query state).
    pub steps: Vec<usize>,
    /// Per query, the first steps of its rollout (empty unless recording was asked for).
    pub paths: Vec<ModelPath<C>>,
    /// The live rollouts' states after every [`RolloutRequest::visit_every`] steps (empty
    /// unless asked for), step by step.
    pub visited: States,
}

/// A member's rollout statistics on a query set (the failure modes of docs/method.md §7).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RolloutDiagnostics {
    /// Share of predicted rewards clamped to their model's range.
    pub clamped_share: Scalar,
    /// Share of rollouts (from non-terminal queries) that ended at the horizon, not a goal.
    pub horizon_share: Scalar,
    /// Predicted rewards above the data's largest non-goal reward on non-terminal steps.
    pub bonus_without_termination: usize,
    /// Mean steps per rollout (from non-terminal queries).
    pub mean_length: Scalar,
}

impl<C: ActionColumn> ModelRollouts<C> {
    /// No rewards yet, for `n` queries.
    fn empty(n: usize) -> Self {
        ModelRollouts {
            q: vec![0.0; n],
            clamped_rewards: 0,
            predicted_rewards: 0,
            bonus_without_termination: 0,
            horizon_ends: 0,
            steps: vec![0; n],
            paths: Vec::new(),
            visited: States::new(0),
        }
    }

    /// The rollouts' diagnostics.
    pub fn diagnostics(&self) -> RolloutDiagnostics {
        let live = self.steps.iter().filter(|&&s| s > 0).count().max(1) as Scalar;
        RolloutDiagnostics {
            clamped_share: self.clamped_rewards as Scalar / self.predicted_rewards.max(1) as Scalar,
            horizon_share: self.horizon_ends as Scalar / live,
            bonus_without_termination: self.bonus_without_termination,
            mean_length: self.predicted_rewards as Scalar / live,
        }
    }
}

/// The first `k` steps of one model rollout from a query `(s_0, a_0)`: what SSWPR
/// (docs/method.md §10) reads.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModelPath<C: QueryColumn = Vec<usize>> {
    /// `s_t` for `t = 1..`, up to `k` states or until the rollout ended.
    pub states: States,
    /// `a_t`, the policy's action at each recorded state.
    pub actions: C,
    /// `CR_t = sum_{u < t} gamma^u r_u` for `t = 1..=k` (constant once the rollout ended).
    pub discounted_rewards: Vec<Scalar>,
    /// The step `tau <= k` at which the predicted state became terminal, if it did (1 for
    /// a query whose own state is terminal; its rewards are then 0).
    pub ended_at: Option<usize>,
    /// This model's own `Q_MB(s_t, a_t)` at each recorded state: the discounted rest of
    /// the same rollout, `sum_{u >= t} gamma^(u - t) r_u`.
    pub tails: Vec<Scalar>,
}

/// The live rows of one member's lockstep rollouts and every buffer a step needs, sized
/// when the batch starts: a step allocates nothing.
struct RolloutBatch<T: Float, C: ActionColumn> {
    /// The query of each live row.
    ids: Vec<usize>,
    /// Current states of the live rows.
    cur: States,
    /// Predicted next states (at least as many rows as `cur`).
    next: States,
    /// The action of each live row at its current state.
    actions: C,
    /// Each live query's policy stream.
    rngs: Vec<Rng>,
    /// Predicted (clamped) rewards of the last step, one vector per reward model.
    rewards: Vec<Vec<Scalar>>,
    /// Which rows go on after the last step.
    keep: Vec<bool>,
    /// Model inputs `(scaled state, encoded action)`, column-major, in the models'
    /// precision.
    inputs: Vec<T>,
    /// The reward model's buffers.
    reward: RewardScratch<T>,
    /// Which live rows the last step ended by termination (not the horizon).
    ends: Vec<bool>,
    /// Each live query's termination stream (a learned classifier's draws; else empty).
    term_rngs: Vec<Rng>,
    /// The termination classifier's buffers.
    term: TerminationScratch<T>,
}

impl<T: Float, C: ActionColumn> RolloutBatch<T, C> {
    /// The queries whose own state is not terminal under `rule`, with their first
    /// actions.
    /// Query `i` draws from the streams' item `first_query + i`.
    fn start(
        request: &RolloutRequest<'_, C>,
        reward_models: usize,
        rule: &RolloutEnds<T>,
        first_query: usize,
    ) -> Self {
        let (task, q) = (request.task, request.queries);
        let ids: Vec<usize> = (0..q.len())
            .filter(|&i| !rule.starts_terminal(task, q.states.row(i)))
            .collect();
        let term_rngs = match rule {
            RolloutEnds::Learned(LearnedTermination::Net(_)) => {
                let label = request.streams.sub_label("termination");
                let streams = Streams::new(request.streams.seed, &label);
                ids.iter().map(|&i| streams.item(first_query + i)).collect()
            }
            _ => Vec::new(),
        };
        let m = ids.len();
        let d = task.state_dim();
        RolloutBatch {
            cur: q.states.select(&ids),
            next: States::zeros(d, m),
            actions: C::select(q.actions, &ids),
            rngs: ids
                .iter()
                .map(|&i| request.streams.item(first_query + i))
                .collect(),
            rewards: vec![vec![0.0; m]; reward_models],
            keep: Vec::with_capacity(m),
            inputs: Vec::with_capacity(m * (d + task.action_width())),
            reward: RewardScratch::default(),
            ends: Vec::with_capacity(m),
            term_rngs,
            term: TerminationScratch::default(),
            ids,
        }
    }

    /// Drops the rows that ended and moves the others to their next states.
    fn advance(&mut self) {
        retain_by(&mut self.ids, &self.keep);
        self.next.retain_rows(&self.keep);
        retain_by(&mut self.rngs, &self.keep);
        if !self.term_rngs.is_empty() {
            retain_by(&mut self.term_rngs, &self.keep);
        }
        std::mem::swap(&mut self.cur, &mut self.next);
        self.next.truncate(self.cur.len());
    }
}

/// What a recording rollout keeps per query: the first `record` steps and every reward
/// (for the tails). With `record = 0` it keeps nothing.
struct PathRecorder<C: ActionColumn> {
    record: usize,
    paths: Vec<ModelPath<C>>,
    rewards: Vec<Vec<Scalar>>,
}

/// Rewards reserved per recorded query up front (longer rollouts grow the buffer).
const REWARDS_RESERVED: usize = 512;

impl<C: ActionColumn> PathRecorder<C> {
    fn new<T: Float>(request: &RolloutRequest<'_, C>, rule: &RolloutEnds<T>) -> Self {
        let (task, q, record) = (request.task, request.queries, request.record);
        if record == 0 {
            return PathRecorder {
                record,
                paths: Vec::new(),
                rewards: Vec::new(),
            };
        }
        let d = task.state_dim();
        let paths = (0..q.len())
            .map(|i| ModelPath {
                states: States::with_capacity(d, record),
                // An empty column of the queries' kind and width.
                actions: C::select(q.actions, &[]),
                discounted_rewards: Vec::with_capacity(record),
                // A terminal query takes no step: it "ends" at the first.
                ended_at: rule.starts_terminal(task, q.states.row(i)).then_some(1),
                tails: Vec::new(),
            })
            .collect();
        let reserve = task.horizon().min(REWARDS_RESERVED);
        PathRecorder {
            record,
            paths,
            rewards: (0..q.len()).map(|_| Vec::with_capacity(reserve)).collect(),
        }
    }

    /// Query `i` earned `reward` at `step`, bringing its return to `q`.
    fn reward(&mut self, i: usize, step: usize, q: Scalar, reward: Scalar, done: bool) {
        if self.record == 0 {
            return;
        }
        self.rewards[i].push(reward);
        if step <= self.record {
            let path = &mut self.paths[i];
            path.discounted_rewards.push(q);
            if done {
                path.ended_at = Some(step);
            }
        }
    }

    /// The live rows' states and actions after `step` steps.
    fn states<T: Float>(&mut self, step: usize, batch: &RolloutBatch<T, C>) {
        if self.record == 0 || step > self.record {
            return;
        }
        for (r, &i) in batch.ids.iter().enumerate() {
            self.paths[i].states.push(batch.cur.row(r));
            self.paths[i].actions.push_from(&batch.actions, r);
        }
    }

    /// The paths, with `CR_t` held after the end and each state's tail.
    fn finish(mut self, gamma: Scalar) -> Vec<ModelPath<C>> {
        for (path, rewards) in self.paths.iter_mut().zip(&self.rewards) {
            // CR_t stays at its last value once the rollout ended.
            let last = path.discounted_rewards.last().copied().unwrap_or(0.0);
            path.discounted_rewards.resize(self.record, last);
            // Tails from the end: tail_u = r_u + gamma tail_(u+1); s_t's is tail_t.
            let mut tail = 0.0;
            let mut tails = vec![0.0; path.states.len()];
            for (u, r) in rewards.iter().enumerate().rev() {
                tail = r + gamma * tail;
                if (1..=tails.len()).contains(&u) {
                    tails[u - 1] = tail;
                }
            }
            path.tails = tails;
        }
        self.paths
    }
}

impl<T: Float> MbeMember<T> {
    /// Rolls the model out from every query of `request` under its policy
    /// (docs/method.md §7), all queries in lockstep, recording `request.record` steps per
    /// query in [`ModelRollouts::paths`] (SSWPR's partial rollouts are the first steps of
    /// the same rollouts that give `Q_MB`).
    ///
    /// # Errors
    /// If the queries do not fit the task or a model fails.
    pub fn rollouts<C: ActionColumn>(
        &self,
        request: &RolloutRequest<'_, C>,
    ) -> Result<ModelRollouts<C>> {
        let mut one = shared_rollouts(&[self], request)?;
        // Invariant: shared_rollouts returns one result per member, and it got one.
        Ok(one.pop().expect("one member in, one rollout set out"))
    }
}

/// Predicted next states of the batch's live rows into `batch.next`, with `transition`;
/// leaves the rows' model inputs in `batch.inputs`.
fn transition_step<T: Float, C: ActionColumn>(
    transition: &TransitionModel<T>,
    task: &dyn Task,
    scaler: &FeatureScaler,
    batch: &mut RolloutBatch<T, C>,
    pred: &mut Predictor<T>,
) -> Result<()> {
    let d = task.state_dim();
    let m = batch.ids.len();
    let w = d + task.action_width();
    batch.inputs.clear();
    batch.inputs.resize(m * w, T::ZERO);
    for i in 0..m {
        for (j, &v) in batch.cur.row(i).iter().enumerate() {
            batch.inputs[j * m + i] = T::from_f64(scaler.scale(j, v));
        }
    }
    batch
        .actions
        .encode_inputs(task.action_space(), d, &mut batch.inputs);
    let x = MatRef::from_column_major_slice(&batch.inputs, m, w);
    transition.next_states(task, scaler, (x, &batch.cur), pred, &mut batch.next)
}

/// Which live rows the step [`transition_step`] just predicted ends by termination under
/// `rule`, into `batch.ends`.
fn termination_step<T: Float, C: ActionColumn>(
    rule: &RolloutEnds<T>,
    task: &dyn Task,
    scaler: &FeatureScaler,
    batch: &mut RolloutBatch<T, C>,
) -> Result<()> {
    batch.ends.clear();
    batch.ends.resize(batch.ids.len(), false);
    rule.step_ends(
        task,
        scaler,
        (&batch.next, &mut batch.term_rngs),
        &mut batch.term,
        &mut batch.ends,
    )
}

/// Member `r`'s (clamped) rewards for the step [`transition_step`] just predicted, into
/// `batch.rewards[r]`. Returns how many were clamped and how many were bonuses without
/// termination.
fn reward_step<T: Float, C: ActionColumn>(
    member: &MbeMember<T>,
    r: usize,
    task: &dyn Task,
    batch: &mut RolloutBatch<T, C>,
    pred: &mut Predictor<T>,
) -> Result<(usize, usize)> {
    let m = batch.ids.len();
    let w = task.state_dim() + task.action_width();
    let x = MatRef::from_column_major_slice(&batch.inputs, m, w);
    let rewards = &mut batch.rewards[r][..m];
    let ends = &batch.ends[..m];
    let clamped = member
        .reward
        .step_rewards((x, ends), pred, &mut batch.reward, rewards)?;
    let bonus = (0..m)
        .filter(|&i| {
            rewards[i] > member.step_reward_max
                && !ends[i]
                && !time_limit_reached(task, batch.next.row(i))
        })
        .count();
    Ok((clamped, bonus))
}

/// Pays every live row the rewards of step `step` (discounted by `discount`) in each
/// reward model's results, ends the rows the step terminated (`batch.ends`) or brought to
/// the horizon, and marks which rows go on (`batch.keep`).
fn settle_step<T: Float, C: ActionColumn>(
    task: &dyn Task,
    batch: &mut RolloutBatch<T, C>,
    (step, discount): (usize, Scalar),
    outs: &mut [ModelRollouts<C>],
    recorders: &mut [PathRecorder<C>],
) {
    batch.keep.clear();
    for row in 0..batch.ids.len() {
        let i = batch.ids[row];
        // A task without a time feature relies on the step cap to end.
        let next = batch.next.row(row);
        let terminated = batch.ends[row];
        let done = terminated || time_limit_reached(task, next) || step >= task.horizon();
        let horizon_end = usize::from(done && !terminated);
        for ((out, recorder), rewards) in outs.iter_mut().zip(&mut *recorders).zip(&batch.rewards) {
            out.q[i] += discount * rewards[row];
            if done {
                out.steps[i] = step;
                out.horizon_ends += horizon_end;
            }
            recorder.reward(i, step, out.q[i], rewards[row], done);
        }
        batch.keep.push(!done);
    }
}

/// The rollouts of several members that share one transition model (the members of one
/// ensemble position under different reward models), as [`MbeMember::rollouts`] gives
/// each of them, in one pass: one result per member, in order.
///
/// Termination is the members' common rule (the task's, or their shared learned one) on
/// the predicted states, and the policy's streams are the request's, so every member's
/// rollouts visit the same states with the same actions;
/// the transition net and the policy run once per step and each reward model pays along
/// the shared paths. Each member's result is bit for bit its own [`MbeMember::rollouts`].
/// A request of more than `request.chunk` queries (when not 0) rolls out in chunks in
/// parallel, each query on the streams' item of its place in the whole request.
///
/// # Errors
/// If `members` is empty, the members' transition models differ, or a model fails.
pub fn shared_rollouts<T: Float, C: ActionColumn>(
    members: &[&MbeMember<T>],
    request: &RolloutRequest<'_, C>,
) -> Result<Vec<ModelRollouts<C>>> {
    let Some(first) = members.first() else {
        return Err(Error::input("shared rollouts", "needs at least one member"));
    };
    if members
        .iter()
        .any(|m| m.transition != first.transition || m.ends != first.ends)
    {
        return Err(Error::input(
            "shared rollouts",
            "the members' transition models or termination rules differ",
        ));
    }
    let task = request.task;
    request
        .queries
        .check_in("model queries", task.state_dim(), task.action_space())?;
    let n = request.queries.len();
    if request.chunk == 0 || n <= request.chunk {
        return rollout_chunk(members, request, 0);
    }
    // Chunks of equal size (to one query), none above the request's.
    let size = n.div_ceil(n.div_ceil(request.chunk));
    let chunks = parallel::try_map_range(n.div_ceil(size), |c| {
        let rows: Vec<usize> = (c * size..n.min((c + 1) * size)).collect();
        let states = request.queries.states.select(&rows);
        let actions = C::select(request.queries.actions, &rows);
        let part = RolloutRequest {
            queries: Queries {
                states: &states,
                actions: actions.rows(),
            },
            ..*request
        };
        rollout_chunk(members, &part, rows[0])
    })?;
    let mut outs: Vec<ModelRollouts<C>> = members.iter().map(|_| ModelRollouts::empty(0)).collect();
    for chunk in chunks {
        for (out, part) in outs.iter_mut().zip(chunk) {
            out.append(part);
        }
    }
    Ok(outs)
}

impl<C: ActionColumn> ModelRollouts<C> {
    /// Appends the rollouts of the queries after this set's.
    fn append(&mut self, next: ModelRollouts<C>) {
        self.q.extend(next.q);
        self.clamped_rewards += next.clamped_rewards;
        self.predicted_rewards += next.predicted_rewards;
        self.bonus_without_termination += next.bonus_without_termination;
        self.horizon_ends += next.horizon_ends;
        self.steps.extend(next.steps);
        self.paths.extend(next.paths);
        if self.visited.is_empty() {
            self.visited = next.visited;
        } else {
            self.visited.extend_from(&next.visited);
        }
    }
}

/// [`shared_rollouts`] of the (checked) queries of `request` in one lockstep batch:
/// the whole request's queries from `first_query` on, so that query `i` draws from the
/// streams' item `first_query + i`.
fn rollout_chunk<T: Float, C: ActionColumn>(
    members: &[&MbeMember<T>],
    request: &RolloutRequest<'_, C>,
    first_query: usize,
) -> Result<Vec<ModelRollouts<C>>> {
    // Invariant: shared_rollouts checked that there is at least one member.
    let first = members[0];
    let task = request.task;
    let scaler = task.scaler()?;
    let mut pred = Predictor::<T>::new();
    let mut scratch = PolicyScratch::default();
    let n = request.queries.len();
    let mut outs: Vec<ModelRollouts<C>> = members.iter().map(|_| ModelRollouts::empty(n)).collect();
    let mut recorders: Vec<PathRecorder<C>> = members
        .iter()
        .map(|_| PathRecorder::new(request, &first.ends))
        .collect();
    let mut batch = RolloutBatch::start(request, members.len(), &first.ends, first_query);
    let (mut discount, mut step) = (1.0, 0);
    while !batch.ids.is_empty() {
        transition_step(&first.transition, task, &scaler, &mut batch, &mut pred)?;
        termination_step(&first.ends, task, &scaler, &mut batch)?;
        for (r, (member, out)) in members.iter().zip(&mut outs).enumerate() {
            let (clamped, bonus) = reward_step(member, r, task, &mut batch, &mut pred)?;
            out.clamped_rewards += clamped;
            out.bonus_without_termination += bonus;
            out.predicted_rewards += batch.ids.len();
        }
        step += 1;
        settle_step(
            task,
            &mut batch,
            (step, discount),
            &mut outs,
            &mut recorders,
        );
        discount *= request.gamma;
        batch.advance();
        if batch.ids.is_empty() {
            break;
        }
        if request.visit_every > 0 && step % request.visit_every == 0 {
            for out in &mut outs {
                if out.visited.width() != batch.cur.width() {
                    out.visited = States::new(batch.cur.width());
                }
                out.visited.extend_from(&batch.cur);
            }
        }
        C::act(
            request.policy,
            batch.cur.view(),
            &mut batch.rngs,
            &mut scratch,
            &mut batch.actions,
        )?;
        for recorder in &mut recorders {
            recorder.states(step, &batch);
        }
    }
    for (out, recorder) in outs.iter_mut().zip(recorders) {
        out.paths = recorder.finish(request.gamma);
    }
    Ok(outs)
}
