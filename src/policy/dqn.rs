//! DQN training on the true environment (docs/method.md §4), producing snapshots to pick the
//! paper's behavior and evaluation policies from.
//!
//! The recipe measured to work (docs/method.md §4): replay buffer 100k, learning after 1000 steps,
//! one update per environment step, hard target copy every 1000 steps, epsilon linear
//! from 1.0 to 0.05 over the first 10% of steps, MSE loss, n-step returns (3 on 2DWorld,
//! 1 on Mountain Car), the time-limit step terminal (t is in the state).

use std::collections::VecDeque;

use faer::Mat;
use rand::RngExt;
use serde::{Deserialize, Serialize};

use super::{PolicyScratch, QPolicy};
use crate::checked::Checked;
use crate::env::{EnvId, Environment};
use crate::nn::{AdamConfig, Loss, NetSpec, Network, Predictor, Trainer};
use crate::scaling::FeatureScaler;
use crate::seed::{Rng, stream};
use crate::{Error, Result, Scalar};

/// DQN hyperparameters (docs/method.md §4). `Default` is the Mountain Car recipe;
/// [`DqnConfig::for_env`] gives each environment's.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DqnConfig {
    /// Environment steps in total.
    pub steps: usize,
    /// Replay buffer capacity (transitions).
    pub buffer: usize,
    /// Steps of pure collection before the first update.
    pub learning_starts: usize,
    /// Environment steps between hard copies of the online net to the target net.
    pub target_every: usize,
    /// Initial exploration rate.
    pub eps_start: Scalar,
    /// Final exploration rate.
    pub eps_end: Scalar,
    /// Share of `steps` over which epsilon decays linearly.
    pub eps_fraction: Scalar,
    /// Steps per bootstrapped return (1 = plain DQN).
    pub n_step: usize,
    /// Discount.
    pub gamma: Scalar,
    /// Minibatch size.
    pub batch: usize,
    /// Adam learning rate.
    pub lr: Scalar,
    /// Environment steps between snapshots of the online net.
    pub snapshot_every: usize,
}

impl Default for DqnConfig {
    fn default() -> Self {
        DqnConfig {
            steps: 500_000,
            buffer: 100_000,
            learning_starts: 1000,
            target_every: 1000,
            eps_start: 1.0,
            eps_end: 0.05,
            eps_fraction: 0.1,
            n_step: 1,
            gamma: 0.99,
            batch: 32,
            lr: 1e-3,
            snapshot_every: 30_000,
        }
    }
}

impl DqnConfig {
    /// The recipe of docs/method.md §4 for `env`: Mountain Car 500k steps of 1-step DQN,
    /// 2DWorld 300k steps with 3-step returns.
    pub fn for_env(env: EnvId) -> Self {
        match env {
            EnvId::MountainCar => DqnConfig::default(),
            EnvId::TwoDWorld => DqnConfig {
                steps: 300_000,
                n_step: 3,
                ..DqnConfig::default()
            },
        }
    }

    /// Validates every field; [`train`] takes the result.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] naming the first field out of range.
    pub fn check(&self) -> Result<Checked<DqnConfig>> {
        let positive = [
            ("dqn.steps", self.steps),
            ("dqn.buffer", self.buffer),
            ("dqn.target_every", self.target_every),
            ("dqn.n_step", self.n_step),
            ("dqn.batch", self.batch),
            ("dqn.snapshot_every", self.snapshot_every),
        ];
        for (name, v) in positive {
            if v == 0 {
                return Err(Error::config(name, "must be at least 1"));
            }
        }
        for (name, v) in [
            ("dqn.eps_start", self.eps_start),
            ("dqn.eps_end", self.eps_end),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err(Error::config(name, "must lie in [0, 1]"));
            }
        }
        if !(self.eps_fraction > 0.0 && self.eps_fraction <= 1.0) {
            return Err(Error::config("dqn.eps_fraction", "must lie in (0, 1]"));
        }
        if !(self.gamma > 0.0 && self.gamma <= 1.0) {
            return Err(Error::config("dqn.gamma", "must lie in (0, 1]"));
        }
        AdamConfig::with_lr(self.lr).check()?;
        Ok(Checked::after_check(self.clone()))
    }

    /// Epsilon after `step` environment steps.
    pub fn epsilon(&self, step: usize) -> Scalar {
        let span = (self.eps_fraction * self.steps as Scalar).max(1.0);
        let frac = (step as Scalar / span).min(1.0);
        self.eps_start + frac * (self.eps_end - self.eps_start)
    }
}

/// The online network at one point of training.
#[derive(Clone, Debug, PartialEq)]
pub struct Snapshot {
    /// Environment steps taken when it was saved.
    pub step: usize,
    /// The Q-network.
    pub net: Network,
}

/// Progress of a training run, reported every 1000 steps.
#[derive(Clone, Copy, Debug)]
pub struct TrainProgress {
    /// Environment steps taken.
    pub step: usize,
    /// Mean undiscounted return of the last 20 finished episodes (NaN before the first).
    pub recent_return: Scalar,
    /// Current exploration rate.
    pub epsilon: Scalar,
}

/// Ring buffer of n-step transitions, stored flat.
struct Replay {
    d: usize,
    cap: usize,
    len: usize,
    next: usize,
    states: Vec<Scalar>,
    actions: Vec<usize>,
    returns: Vec<Scalar>,
    next_states: Vec<Scalar>,
    /// `gamma^k` for a non-terminal n-step transition of k steps, 0 if terminal.
    bootstrap: Vec<Scalar>,
}

impl Replay {
    fn new(d: usize, cap: usize) -> Self {
        Replay {
            d,
            cap,
            len: 0,
            next: 0,
            states: vec![0.0; cap * d],
            actions: vec![0; cap],
            returns: vec![0.0; cap],
            next_states: vec![0.0; cap * d],
            bootstrap: vec![0.0; cap],
        }
    }

    fn push(&mut self, s: &[Scalar], a: usize, ret: Scalar, s2: &[Scalar], bootstrap: Scalar) {
        let i = self.next;
        self.states[i * self.d..(i + 1) * self.d].copy_from_slice(s);
        self.next_states[i * self.d..(i + 1) * self.d].copy_from_slice(s2);
        self.actions[i] = a;
        self.returns[i] = ret;
        self.bootstrap[i] = bootstrap;
        self.next = (self.next + 1) % self.cap;
        self.len = (self.len + 1).min(self.cap);
    }
}

/// The online and target networks with everything one gradient step needs, sized once.
struct Learner {
    net: Network,
    target: Network,
    trainer: Trainer,
    predictor: Predictor,
    scaler: FeatureScaler,
    x: Mat<Scalar>,
    x2: Mat<Scalar>,
    acts: Vec<usize>,
    y: Vec<Scalar>,
    idx: Vec<usize>,
}

impl Learner {
    fn new(env: &dyn Environment, config: &DqnConfig, init_rng: &mut Rng) -> Result<Self> {
        let (d, b) = (env.state_dim(), config.batch);
        let net = Network::init(NetSpec::dqn(d, env.n_actions()), init_rng)?;
        Ok(Learner {
            target: net.clone(),
            trainer: Trainer::new(&net, &AdamConfig::with_lr(config.lr).check()?),
            net,
            predictor: Predictor::new(),
            scaler: env.scaler()?,
            x: Mat::zeros(b, d),
            x2: Mat::zeros(b, d),
            acts: vec![0; b],
            y: vec![0.0; b],
            idx: vec![0; b],
        })
    }

    /// One update on a minibatch drawn from `replay` with `sampler`: MSE to
    /// `return + bootstrap * max_a Q_target(s', a)`.
    fn update(&mut self, replay: &Replay, sampler: &mut Rng) -> Result<()> {
        let d = replay.d;
        for (k, i) in self.idx.iter_mut().enumerate() {
            *i = sampler.random_range(0..replay.len);
            for j in 0..d {
                self.x[(k, j)] = self.scaler.scale(j, replay.states[*i * d + j]);
                self.x2[(k, j)] = self.scaler.scale(j, replay.next_states[*i * d + j]);
            }
            self.acts[k] = replay.actions[*i];
        }
        let n_act = self.net.outputs();
        let q2 = self.predictor.predict(&self.target, self.x2.as_ref())?;
        for (k, &i) in self.idx.iter().enumerate() {
            let best = (0..n_act)
                .map(|a| q2[(k, a)])
                .fold(Scalar::NEG_INFINITY, Scalar::max);
            self.y[k] = replay.returns[i] + replay.bootstrap[i] * best;
        }
        self.trainer.q_step(
            &mut self.net,
            self.x.as_ref(),
            &self.acts,
            &self.y,
            Loss::Mse,
        )?;
        Ok(())
    }
}

/// The last `n` steps awaiting their n-step return.
struct NStep {
    pending: VecDeque<(Vec<Scalar>, usize, Scalar)>,
    n: usize,
    gamma: Scalar,
}

impl NStep {
    /// Records a step; pushes to `replay` the transitions whose n-step return is now
    /// known: the oldest one after `n` steps, every pending one at the episode's end.
    fn step(
        &mut self,
        replay: &mut Replay,
        (s, a, r): (&[Scalar], usize, Scalar),
        next: &[Scalar],
        done: bool,
    ) {
        self.pending.push_back((s.to_vec(), a, r));
        if self.pending.len() == self.n && !done {
            let ret = discounted(&self.pending, self.gamma);
            let (s0, a0, _) = self
                .pending
                .pop_front()
                .unwrap_or_else(|| unreachable!("len == n_step"));
            replay.push(&s0, a0, ret, next, self.gamma.powi(self.n as i32));
        }
        if done {
            // Flush: every pending start gets its (shorter) terminal return.
            while !self.pending.is_empty() {
                let ret = discounted(&self.pending, self.gamma);
                let (s0, a0, _) = self
                    .pending
                    .pop_front()
                    .unwrap_or_else(|| unreachable!("non-empty"));
                replay.push(&s0, a0, ret, next, 0.0);
            }
        }
    }
}

/// Trains a DQN on `env` with seed `seed` and returns its snapshots (every
/// `snapshot_every` steps, and the final net). `progress` is called every 1000 steps.
pub fn train(
    env: &dyn Environment,
    config: &Checked<DqnConfig>,
    seed: u64,
    progress: &mut dyn FnMut(TrainProgress),
) -> Result<Vec<Snapshot>> {
    let config: &DqnConfig = config;
    let id = format!("dqn/{}/seed{seed}", env.name());
    let (d, n_act) = (env.state_dim(), env.n_actions());
    let mut init_rng = stream(seed, &format!("{id}/init"));
    let mut explore = stream(seed, &format!("{id}/explore"));
    let mut sampler = stream(seed, &format!("{id}/replay"));
    let mut learner = Learner::new(env, config, &mut init_rng)?;
    let mut replay = Replay::new(d, config.buffer);
    let mut scratch = PolicyScratch::default();
    let mut nstep = NStep {
        pending: VecDeque::new(),
        n: config.n_step,
        gamma: config.gamma,
    };
    let (mut state, mut next) = (vec![0.0; d], vec![0.0; d]);
    env.reset(&mut explore, &mut state);
    let mut episode_return = 0.0;
    let mut recent: VecDeque<Scalar> = VecDeque::new();
    let mut snapshots = Vec::new();
    let mut one_action = [0usize];
    for step in 0..config.steps {
        let eps = config.epsilon(step);
        let action = if explore.random::<Scalar>() < eps {
            explore.random_range(0..n_act)
        } else {
            let s = Mat::from_fn(1, d, |_, j| state[j]);
            let (net, scaler) = (&learner.net, &learner.scaler);
            super::greedy_actions(net, scaler, s.as_ref(), &mut scratch, &mut one_action);
            one_action[0]
        };
        let (reward, done) = env.step(&state, action, &mut next);
        episode_return += reward;
        nstep.step(&mut replay, (&state, action, reward), &next, done);
        if done {
            recent.push_back(episode_return);
            if recent.len() > 20 {
                recent.pop_front();
            }
            episode_return = 0.0;
            env.reset(&mut explore, &mut state);
        } else {
            state.copy_from_slice(&next);
        }
        if step >= config.learning_starts && replay.len >= config.batch {
            learner
                .update(&replay, &mut sampler)
                .map_err(|e| Error::NonFinite {
                    context: format!("{id}: at environment step {}: {e}", step + 1),
                })?;
        }
        let done_steps = step + 1;
        if done_steps % config.target_every == 0 {
            learner.target.params_mut().copy_from(learner.net.params());
        }
        if done_steps % config.snapshot_every == 0 || done_steps == config.steps {
            snapshots.push(Snapshot {
                step: done_steps,
                net: learner.net.clone(),
            });
        }
        if done_steps % 1000 == 0 || done_steps == config.steps {
            progress(TrainProgress {
                step: done_steps,
                recent_return: mean_or_nan(&recent),
                epsilon: eps,
            });
        }
    }
    Ok(snapshots)
}

/// The mean of the recent episode returns (NaN before the first episode ends).
fn mean_or_nan(recent: &VecDeque<Scalar>) -> Scalar {
    if recent.is_empty() {
        Scalar::NAN
    } else {
        recent.iter().sum::<Scalar>() / recent.len() as Scalar
    }
}

/// `sum_k gamma^k r_k` over the pending steps.
fn discounted(pending: &VecDeque<(Vec<Scalar>, usize, Scalar)>, gamma: Scalar) -> Scalar {
    let mut g = 1.0;
    let mut total = 0.0;
    for (_, _, r) in pending {
        total += g * r;
        g *= gamma;
    }
    total
}

/// The snapshot as a policy with exploration `epsilon`.
pub fn snapshot_policy(env: &dyn Environment, snap: &Snapshot, epsilon: Scalar) -> Result<QPolicy> {
    QPolicy::new(snap.net.clone(), env.scaler()?, epsilon)
}
