//! Model rollouts (docs/method.md §7, §10): every query of a batch rolled out in lockstep
//! under the evaluation policy, one batched forward pass per model per step, recording
//! the first steps of each rollout for SSWPR when asked.

use faer::MatRef;
use serde::{Deserialize, Serialize};

use super::member::MbeMember;
use super::reward::RewardScratch;
use crate::env::Task;
use crate::nn::{Float, Predictor};
use crate::policy::rollout::retain_by;
use crate::policy::{Policy, PolicyScratch};
use crate::scaling::FeatureScaler;
use crate::seed::{Rng, Streams};
use crate::states::{Queries, States};
use crate::{Result, Scalar};

/// A batch of model rollouts: from which queries, under which policy, how far to record.
#[derive(Clone, Copy, Debug)]
pub struct RolloutRequest<'a> {
    /// What is known of the task: bounds, time feature, termination rule, horizon.
    pub task: &'a dyn Task,
    /// The policy the rollouts follow after each query's own first action.
    pub policy: &'a dyn Policy,
    /// Where the rollouts start: `(s_0, a_0)` per query.
    pub queries: Queries<'a>,
    /// Discount.
    pub gamma: Scalar,
    /// Query `i` draws its policy randomness from `streams.item(i)`.
    pub streams: Streams<'a>,
    /// Steps of each rollout to record for SSWPR (0: record nothing).
    pub record: usize,
}

/// The result of rolling a member out from a batch of queries.
#[derive(Clone, Debug, PartialEq)]
pub struct ModelRollouts {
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
    pub paths: Vec<ModelPath>,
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

impl ModelRollouts {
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
pub struct ModelPath {
    /// `s_t` for `t = 1..`, up to `k` states or until the rollout ended.
    pub states: States,
    /// `a_t`, the policy's action at each recorded state.
    pub actions: Vec<usize>,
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
struct RolloutBatch<T> {
    /// The query of each live row.
    ids: Vec<usize>,
    /// Current states of the live rows.
    cur: States,
    /// Predicted next states (at least as many rows as `cur`).
    next: States,
    /// The action of each live row at its current state.
    actions: Vec<usize>,
    /// Each live query's policy stream.
    rngs: Vec<Rng>,
    /// Predicted (clamped) rewards of the last step.
    rewards: Vec<Scalar>,
    /// Which rows go on after the last step.
    keep: Vec<bool>,
    /// Model inputs `(scaled state, one-hot action)`, column-major, in the models'
    /// precision.
    inputs: Vec<T>,
    /// The reward model's buffers.
    reward: RewardScratch<T>,
}

impl<T: Float> RolloutBatch<T> {
    /// The queries whose own state is not terminal, with their first actions.
    fn start(request: &RolloutRequest<'_>) -> Self {
        let (task, q) = (request.task, request.queries);
        let ids: Vec<usize> = (0..q.len())
            .filter(|&i| !task.is_terminal(q.states.row(i)))
            .collect();
        let m = ids.len();
        let d = task.state_dim();
        RolloutBatch {
            cur: q.states.select(&ids),
            next: States::zeros(d, m),
            actions: ids.iter().map(|&i| q.actions[i]).collect(),
            rngs: ids.iter().map(|&i| request.streams.item(i)).collect(),
            rewards: vec![0.0; m],
            keep: Vec::with_capacity(m),
            inputs: Vec::with_capacity(m * (d + task.n_actions())),
            reward: RewardScratch::default(),
            ids,
        }
    }

    /// Drops the rows that ended and moves the others to their next states.
    fn advance(&mut self) {
        retain_by(&mut self.ids, &self.keep);
        self.next.retain_rows(&self.keep);
        retain_by(&mut self.rngs, &self.keep);
        std::mem::swap(&mut self.cur, &mut self.next);
        self.next.truncate(self.cur.len());
    }
}

/// What a recording rollout keeps per query: the first `record` steps and every reward
/// (for the tails). With `record = 0` it keeps nothing.
struct PathRecorder {
    record: usize,
    paths: Vec<ModelPath>,
    rewards: Vec<Vec<Scalar>>,
}

/// Rewards reserved per recorded query up front (longer rollouts grow the buffer).
const REWARDS_RESERVED: usize = 512;

impl PathRecorder {
    fn new(request: &RolloutRequest<'_>) -> Self {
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
                actions: Vec::with_capacity(record),
                discounted_rewards: Vec::with_capacity(record),
                // A terminal query takes no step: it "ends" at the first.
                ended_at: task.is_terminal(q.states.row(i)).then_some(1),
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
    fn states<T: Float>(&mut self, step: usize, batch: &RolloutBatch<T>) {
        if self.record == 0 || step > self.record {
            return;
        }
        for (r, &i) in batch.ids.iter().enumerate() {
            self.paths[i].states.push(batch.cur.row(r));
            self.paths[i].actions.push(batch.actions[r]);
        }
    }

    /// The paths, with `CR_t` held after the end and each state's tail.
    fn finish(mut self, gamma: Scalar) -> Vec<ModelPath> {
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
    /// One model step for the batch's live rows: predicted next states into `batch.next`
    /// and their (clamped) rewards into `batch.rewards`. Returns how many rewards were
    /// clamped and how many were bonuses without termination.
    fn step_batch(
        &self,
        task: &dyn Task,
        scaler: &FeatureScaler,
        batch: &mut RolloutBatch<T>,
        pred: &mut Predictor<T>,
    ) -> Result<(usize, usize)> {
        let (d, n_act) = (task.state_dim(), task.n_actions());
        let m = batch.ids.len();
        let w = d + n_act;
        batch.inputs.clear();
        batch.inputs.resize(m * w, T::ZERO);
        for i in 0..m {
            for (j, &v) in batch.cur.row(i).iter().enumerate() {
                batch.inputs[j * m + i] = T::from_f64(scaler.scale(j, v));
            }
            batch.inputs[(d + batch.actions[i]) * m + i] = T::ONE;
        }
        let x = MatRef::from_column_major_slice(&batch.inputs, m, w);
        self.transition
            .next_states(task, scaler, (x, &batch.cur), pred, &mut batch.next)?;
        let clamped = self.reward.step_rewards(
            task,
            (x, &batch.next),
            pred,
            &mut batch.reward,
            &mut batch.rewards[..m],
        )?;
        let bonus = (0..m)
            .filter(|&i| {
                batch.rewards[i] > self.step_reward_max && !task.is_terminal(batch.next.row(i))
            })
            .count();
        Ok((clamped, bonus))
    }

    /// Rolls the model out from every query of `request` under its policy
    /// (docs/method.md §7), all queries in lockstep, recording `request.record` steps per
    /// query in [`ModelRollouts::paths`] (SSWPR's partial rollouts are the first steps of
    /// the same rollouts that give `Q_MB`).
    pub fn rollouts(&self, request: &RolloutRequest<'_>) -> Result<ModelRollouts> {
        let task = request.task;
        request
            .queries
            .check("model queries", task.state_dim(), task.n_actions())?;
        let scaler = task.scaler()?;
        let mut pred = Predictor::<T>::new();
        let mut scratch = PolicyScratch::default();
        let mut out = ModelRollouts {
            q: vec![0.0; request.queries.len()],
            clamped_rewards: 0,
            predicted_rewards: 0,
            bonus_without_termination: 0,
            horizon_ends: 0,
            steps: vec![0; request.queries.len()],
            paths: Vec::new(),
        };
        let mut recorder = PathRecorder::new(request);
        let mut batch = RolloutBatch::start(request);
        let (mut discount, mut step) = (1.0, 0);
        while !batch.ids.is_empty() {
            let (clamped, bonus) = self.step_batch(task, &scaler, &mut batch, &mut pred)?;
            out.clamped_rewards += clamped;
            out.bonus_without_termination += bonus;
            out.predicted_rewards += batch.ids.len();
            step += 1;
            batch.keep.clear();
            for r in 0..batch.ids.len() {
                let i = batch.ids[r];
                out.q[i] += discount * batch.rewards[r];
                // A task without a time feature relies on the step cap to end.
                let next = batch.next.row(r);
                let done = task.is_terminal(next) || step >= task.horizon();
                if done {
                    out.steps[i] = step;
                    out.horizon_ends += usize::from(!task.is_goal(next));
                }
                recorder.reward(i, step, out.q[i], batch.rewards[r], done);
                batch.keep.push(!done);
            }
            discount *= request.gamma;
            batch.advance();
            if batch.ids.is_empty() {
                break;
            }
            batch.actions.truncate(batch.ids.len());
            request.policy.act(
                batch.cur.view(),
                &mut batch.rngs,
                &mut scratch,
                &mut batch.actions,
            );
            recorder.states(step, &batch);
        }
        out.paths = recorder.finish(request.gamma);
        Ok(out)
    }
}
