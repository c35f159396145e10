//! Model-based evaluation (docs/method.md §7): learned reward and transition nets, rolled out
//! under the evaluation policy.
//!
//! Both nets read `(scaled state, one-hot action)` through `3 x 200` ReLU layers. The
//! reward net predicts `r`; the transition net predicts the change of the physical
//! features (all but the time step) in scaled units, each divided by its standard
//! deviation over the training data (a deviation, docs/method.md §14: the raw scaled
//! changes are about 0.01-0.04 on 2DWorld, below the output noise of a net trained with
//! Adam at lr 5e-4, and their held-out error plateaued at 40% of the "no change"
//! baseline). Inputs keep the fixed bounds scaling of §1. The time step advances by
//! exactly one and termination is the environment's own rule: both are known structure,
//! not learned. Each net trains with Adam (lr 5e-4, batch 32) for at most 50000 steps,
//! checks its validation loss every 1000 steps, stops after 7 checks without
//! improvement and keeps its best weights.
//!
//! `Q_MB(s, a)` rolls the model out from `s` with `a`, then the policy, all queries in
//! one lockstep batch: predicted physical features are clamped to the environment's
//! bounds and predicted rewards to the range of rewards in the training data, and the
//! discounted rewards are summed until the predicted state is terminal (or, for a task
//! without a time feature, for at most `horizon` steps).

use faer::{Mat, MatRef};
use rand::RngExt;
use rand::seq::SliceRandom;
use serde::{Deserialize, Serialize};

use crate::data::Dataset;
use crate::env::Task;
use crate::nn::{AdamConfig, NetSpec, Network, Predictor, Trainer};
use crate::policy::rollout::retain_by;
use crate::policy::{Policy, PolicyScratch};
use crate::scaling::FeatureScaler;
use crate::seed::{Rng, Streams, stream};
use crate::states::{Queries, States};
use crate::{Error, Result, Scalar};

/// Model-based hyperparameters (docs/method.md §7).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MbeConfig {
    /// Step budget per net.
    pub max_steps: usize,
    /// Minibatch size.
    pub batch: usize,
    /// Adam learning rate.
    pub lr: Scalar,
    /// Steps between validation checks.
    pub check_every: usize,
    /// Checks without improvement before stopping.
    pub patience: usize,
    /// Share of episodes held out for validation.
    pub val_fraction: Scalar,
}

impl Default for MbeConfig {
    fn default() -> Self {
        MbeConfig {
            max_steps: 50_000,
            batch: 32,
            lr: 5e-4,
            check_every: 1000,
            patience: 7,
            val_fraction: 0.1,
        }
    }
}

impl MbeConfig {
    /// Validates every field.
    pub fn check(&self) -> Result<()> {
        for (name, v) in [
            ("mbe.max_steps", self.max_steps),
            ("mbe.batch", self.batch),
            ("mbe.check_every", self.check_every),
            ("mbe.patience", self.patience),
        ] {
            if v == 0 {
                return Err(Error::config(name, "must be at least 1"));
            }
        }
        if !(self.val_fraction > 0.0 && self.val_fraction < 1.0) {
            return Err(Error::config("mbe.val_fraction", "must lie in (0, 1)"));
        }
        AdamConfig::with_lr(self.lr).check()
    }
}

/// Splits logged data for model training (docs/method.md §5): a `fraction` of the episodes,
/// chosen by `seed`, is the validation set.
pub fn mbe_split(data: &Dataset, fraction: Scalar, seed: u64) -> Result<(Dataset, Dataset)> {
    let mut ids: Vec<usize> = data.episode.clone();
    ids.dedup();
    ids.sort_unstable();
    ids.dedup();
    let n_val = ((ids.len() as Scalar) * fraction).round() as usize;
    if n_val == 0 || n_val >= ids.len() {
        return Err(Error::config(
            "mbe.val_fraction",
            format!(
                "{fraction} of {} episodes leaves no training or no validation episode",
                ids.len()
            ),
        ));
    }
    let mut rng = stream(seed, "mbe/split");
    ids.shuffle(&mut rng);
    let mut val: Vec<usize> = ids[..n_val].to_vec();
    val.sort_unstable();
    let is_val = |e: usize| val.binary_search(&e).is_ok();
    Ok((
        data.episodes_where(|e| !is_val(e)),
        data.episodes_where(is_val),
    ))
}

/// Model inputs and targets of a data set.
struct ModelData {
    x: Mat<Scalar>,
    reward: Mat<Scalar>,
    delta: Mat<Scalar>,
}

/// Per-feature standard deviation of the scaled changes (floored so constant features
/// do not divide by zero).
fn delta_scales(delta: &Mat<Scalar>) -> Vec<Scalar> {
    let n = delta.nrows().max(2) as Scalar;
    (0..delta.ncols())
        .map(|j| {
            let mean = (0..delta.nrows()).map(|i| delta[(i, j)]).sum::<Scalar>() / n;
            let var = (0..delta.nrows())
                .map(|i| (delta[(i, j)] - mean).powi(2))
                .sum::<Scalar>()
                / (n - 1.0);
            var.sqrt().max(1e-6)
        })
        .collect()
}

fn standardize(delta: &mut Mat<Scalar>, scales: &[Scalar]) {
    for j in 0..delta.ncols() {
        for i in 0..delta.nrows() {
            delta[(i, j)] /= scales[j];
        }
    }
}

/// Number of learned (physical) features: all but the time step, if there is one.
fn learned(d: usize, time: Option<usize>) -> usize {
    d - usize::from(time.is_some())
}

fn model_data(
    data: &Dataset,
    scaler: &FeatureScaler,
    n_actions: usize,
    time: Option<usize>,
) -> ModelData {
    let (n, d) = (data.len(), data.state_dim());
    let mut z = vec![0.0; d];
    let mut z2 = vec![0.0; d];
    let mut x = Mat::zeros(n, d + n_actions);
    let mut delta = Mat::zeros(n, learned(d, time));
    for i in 0..n {
        scaler.scale_into(data.state(i), &mut z);
        scaler.scale_into(data.next_state(i), &mut z2);
        for j in 0..d {
            x[(i, j)] = z[j];
        }
        x[(i, d + data.actions[i])] = 1.0;
        for (k, j) in (0..d).filter(|&j| Some(j) != time).enumerate() {
            delta[(i, k)] = z2[j] - z[j];
        }
    }
    ModelData {
        x,
        reward: Mat::from_fn(n, 1, |i, _| data.rewards[i]),
        delta,
    }
}

/// One fitted net's training record.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NetRecord {
    /// Validation MSE at every check.
    pub val_curve: Vec<Scalar>,
    /// Steps trained.
    pub steps: usize,
    /// The best validation MSE (that of the kept weights).
    pub best_val: Scalar,
}

/// A fitted model-based member: reward and transition nets.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MbeMember {
    /// Predicts the reward.
    pub reward_net: Network,
    /// Predicts the change of the physical features, in scaled units divided by
    /// `delta_scale`.
    pub transition_net: Network,
    /// Standard deviation of each scaled change over the training data.
    pub delta_scale: Vec<Scalar>,
    /// Smallest reward in the training data.
    pub reward_min: Scalar,
    /// Largest reward in the training data.
    pub reward_max: Scalar,
    /// Training record of the reward net.
    pub reward_record: NetRecord,
    /// Training record of the transition net.
    pub transition_record: NetRecord,
}

/// Fits one net on `(inputs, targets)` pairs with early stopping on the validation pair.
fn fit_net(
    spec: NetSpec,
    (train_x, train_y): (&Mat<Scalar>, &Mat<Scalar>),
    (val_x, val_y): (&Mat<Scalar>, &Mat<Scalar>),
    config: &MbeConfig,
    rng: &mut Rng,
    name: &str,
) -> Result<(Network, NetRecord)> {
    let mut net = Network::init(spec, rng)?;
    let mut trainer = Trainer::new(&net, AdamConfig::with_lr(config.lr))?;
    let mut pred = Predictor::new();
    let (b, n) = (config.batch, train_x.nrows());
    let (mut x, mut y) = (
        Mat::zeros(b, train_x.ncols()),
        Mat::zeros(b, train_y.ncols()),
    );
    let mut best = net.clone();
    let mut best_val = Scalar::INFINITY;
    let mut since_best = 0;
    let mut curve = Vec::new();
    let mut step = 0;
    while step < config.max_steps {
        for k in 0..b {
            let i = rng.random_range(0..n);
            for j in 0..x.ncols() {
                x[(k, j)] = train_x[(i, j)];
            }
            for j in 0..y.ncols() {
                y[(k, j)] = train_y[(i, j)];
            }
        }
        trainer
            .regression_step(&mut net, x.as_ref(), y.as_ref())
            .map_err(|e| Error::NonFinite {
                context: format!("{name}, step {}: {e}", step + 1),
            })?;
        step += 1;
        if step % config.check_every == 0 {
            let p = pred.predict(&net, val_x.as_ref())?;
            let mut se = 0.0;
            for i in 0..val_y.nrows() {
                for j in 0..val_y.ncols() {
                    se += (p[(i, j)] - val_y[(i, j)]).powi(2);
                }
            }
            let mse = se / (val_y.nrows() * val_y.ncols()).max(1) as Scalar;
            curve.push(mse);
            if mse < best_val {
                best_val = mse;
                best.params_mut().copy_from(net.params());
                since_best = 0;
            } else {
                since_best += 1;
                if since_best >= config.patience {
                    break;
                }
            }
        }
    }
    if curve.is_empty() {
        best = net;
    }
    Ok((
        best,
        NetRecord {
            val_curve: curve,
            steps: step,
            best_val,
        },
    ))
}

/// Fits one member on `train`, validating on `val`, from the stream `rng`.
pub fn fit(
    train: &Dataset,
    val: &Dataset,
    env: &dyn Task,
    config: &MbeConfig,
    rng: &mut Rng,
    name: &str,
) -> Result<MbeMember> {
    config.check()?;
    if train.is_empty() || val.is_empty() {
        return Err(Error::input(
            name,
            "needs training and validation transitions",
        ));
    }
    if train.state_dim() != env.state_dim() {
        return Err(Error::shape(
            format!("{name}: data states"),
            env.state_dim(),
            train.state_dim(),
        ));
    }
    let (d, n_act, time) = (env.state_dim(), env.n_actions(), env.time_feature());
    let scaler = env.scaler()?;
    let mut tr = model_data(train, &scaler, n_act, time);
    let mut va = model_data(val, &scaler, n_act, time);
    let delta_scale = delta_scales(&tr.delta);
    standardize(&mut tr.delta, &delta_scale);
    standardize(&mut va.delta, &delta_scale);
    let (reward_net, reward_record) = fit_net(
        NetSpec::mbe(d + n_act, 1),
        (&tr.x, &tr.reward),
        (&va.x, &va.reward),
        config,
        rng,
        &format!("{name}/reward"),
    )?;
    let (transition_net, transition_record) = fit_net(
        NetSpec::mbe(d + n_act, learned(d, time)),
        (&tr.x, &tr.delta),
        (&va.x, &va.delta),
        config,
        rng,
        &format!("{name}/transition"),
    )?;
    let reward_min = train
        .rewards
        .iter()
        .copied()
        .fold(Scalar::INFINITY, Scalar::min);
    let reward_max = train
        .rewards
        .iter()
        .copied()
        .fold(Scalar::NEG_INFINITY, Scalar::max);
    Ok(MbeMember {
        reward_net,
        transition_net,
        delta_scale,
        reward_min,
        reward_max,
        reward_record,
        transition_record,
    })
}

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
    /// Predicted rewards that were clamped to the training range.
    pub clamped_rewards: usize,
    /// Predicted rewards in all.
    pub predicted_rewards: usize,
    /// Per query, the first steps of its rollout (empty unless recording was asked for).
    pub paths: Vec<ModelPath>,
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
struct RolloutBatch {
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
    /// Model inputs `(scaled state, one-hot action)`, column-major.
    inputs: Vec<Scalar>,
}

impl RolloutBatch {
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
    fn states(&mut self, step: usize, batch: &RolloutBatch) {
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

impl MbeMember {
    /// One model step for the batch's live rows: predicted (clamped) rewards into
    /// `batch.rewards` and next states into `batch.next`. Returns how many rewards were
    /// clamped.
    fn step_batch(
        &self,
        task: &dyn Task,
        scaler: &FeatureScaler,
        batch: &mut RolloutBatch,
        pred: &mut Predictor,
    ) -> Result<usize> {
        let (d, n_act, time) = (task.state_dim(), task.n_actions(), task.time_feature());
        let m = batch.ids.len();
        let w = d + n_act;
        batch.inputs.clear();
        batch.inputs.resize(m * w, 0.0);
        for i in 0..m {
            for (j, &v) in batch.cur.row(i).iter().enumerate() {
                batch.inputs[j * m + i] = scaler.scale(j, v);
            }
            batch.inputs[(d + batch.actions[i]) * m + i] = 1.0;
        }
        let x = MatRef::from_column_major_slice(&batch.inputs, m, w);
        let mut clamped = 0;
        {
            let r = pred.predict(&self.reward_net, x)?;
            for i in 0..m {
                let raw = r[(i, 0)];
                let c = raw.clamp(self.reward_min, self.reward_max);
                if c != raw {
                    clamped += 1;
                }
                batch.rewards[i] = c;
            }
        }
        let delta = pred.predict(&self.transition_net, x)?;
        let (lo, hi) = (task.lower(), task.upper());
        for i in 0..m {
            let mut k = 0;
            for j in 0..d {
                let v = if Some(j) == time {
                    batch.cur.row(i)[j] + 1.0
                } else {
                    let z = x[(i, j)] + delta[(i, k)] * self.delta_scale[k];
                    k += 1;
                    scaler.unscale(j, z).clamp(lo[j], hi[j])
                };
                batch.next.row_mut(i)[j] = v;
            }
        }
        Ok(clamped)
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
        let mut pred = Predictor::new();
        let mut scratch = PolicyScratch::default();
        let mut out = ModelRollouts {
            q: vec![0.0; request.queries.len()],
            clamped_rewards: 0,
            predicted_rewards: 0,
            paths: Vec::new(),
        };
        let mut recorder = PathRecorder::new(request);
        let mut batch = RolloutBatch::start(request);
        let (mut discount, mut step) = (1.0, 0);
        while !batch.ids.is_empty() {
            out.clamped_rewards += self.step_batch(task, &scaler, &mut batch, &mut pred)?;
            out.predicted_rewards += batch.ids.len();
            step += 1;
            batch.keep.clear();
            for r in 0..batch.ids.len() {
                let i = batch.ids[r];
                out.q[i] += discount * batch.rewards[r];
                // A task without a time feature relies on the step cap to end.
                let done = task.is_terminal(batch.next.row(r)) || step >= task.horizon();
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
