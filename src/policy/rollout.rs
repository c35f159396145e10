//! Lockstep rollouts of a policy on the true environment.
//!
//! Episodes run in fixed chunks of [`CHUNK`] that advance together: one batched policy
//! forward per step for the chunk's live episodes, finished ones dropping out. Chunks
//! run in parallel with rayon. Episode `i` draws its reset state and every random
//! action from its own stream `(seed, "<label>/<i>")`, and chunk composition depends
//! only on episode indices, so results are byte-identical for any thread count.

use faer::Mat;
use rayon::prelude::*;

use super::{Policy, PolicyScratch};
use crate::env::Environment;
use crate::seed::{Rng, stream};
use crate::{Error, Result, Scalar};

/// Episodes per lockstep batch.
pub const CHUNK: usize = 64;

/// One recorded step.
#[derive(Clone, Debug, PartialEq)]
pub struct Step {
    /// State before the step.
    pub state: Vec<Scalar>,
    /// Action taken.
    pub action: usize,
    /// Reward received.
    pub reward: Scalar,
    /// State after the step.
    pub next_state: Vec<Scalar>,
    /// Whether `next_state` is terminal.
    pub done: bool,
}

/// What one episode produced.
#[derive(Clone, Debug, PartialEq)]
pub struct EpisodeOutcome {
    /// `sum_t gamma^t r_t`.
    pub discounted_return: Scalar,
    /// `sum_t r_t`.
    pub undiscounted_return: Scalar,
    /// Number of steps taken.
    pub steps: usize,
    /// The steps, when recording was asked for (else empty).
    pub trajectory: Vec<Step>,
}

/// How episodes start.
#[derive(Clone, Copy, Debug)]
pub enum Starts<'a> {
    /// From the environment's reset distribution (drawn from each episode's stream).
    Reset(usize),
    /// From given states, each with a given first action (ground truth of Q(s, a)).
    StateActions(&'a [Vec<Scalar>], &'a [usize]),
}

impl Starts<'_> {
    fn len(&self) -> usize {
        match self {
            Starts::Reset(n) => *n,
            Starts::StateActions(s, _) => s.len(),
        }
    }
}

/// Runs episodes of `policy` on `env` with discount `gamma`; episode `i` uses the stream
/// `(seed, "<label>/<i>")`. With `record`, every step is kept.
pub fn run_episodes(
    env: &dyn Environment,
    policy: &dyn Policy,
    starts: Starts<'_>,
    gamma: Scalar,
    seed: u64,
    label: &str,
    record: bool,
) -> Result<Vec<EpisodeOutcome>> {
    if policy.n_actions() != env.n_actions() {
        return Err(Error::shape(
            "policy actions",
            env.n_actions(),
            policy.n_actions(),
        ));
    }
    if let Starts::StateActions(states, actions) = starts {
        if states.len() != actions.len() {
            return Err(Error::shape("start actions", states.len(), actions.len()));
        }
        for (i, (s, &a)) in states.iter().zip(actions).enumerate() {
            if s.len() != env.state_dim() {
                return Err(Error::shape(
                    format!("start state {i}"),
                    env.state_dim(),
                    s.len(),
                ));
            }
            if a >= env.n_actions() {
                return Err(Error::input(
                    format!("start {i}"),
                    format!("action {a} out of range"),
                ));
            }
        }
    }
    let n = starts.len();
    let chunks: Vec<(usize, usize)> = (0..n)
        .step_by(CHUNK)
        .map(|s| (s, (s + CHUNK).min(n)))
        .collect();
    let results: Vec<Vec<EpisodeOutcome>> = chunks
        .par_iter()
        .map(|&(lo, hi)| run_chunk(env, policy, starts, lo, hi, gamma, seed, label, record))
        .collect();
    Ok(results.into_iter().flatten().collect())
}

#[allow(clippy::too_many_arguments)]
fn run_chunk(
    env: &dyn Environment,
    policy: &dyn Policy,
    starts: Starts<'_>,
    lo: usize,
    hi: usize,
    gamma: Scalar,
    seed: u64,
    label: &str,
    record: bool,
) -> Vec<EpisodeOutcome> {
    let d = env.state_dim();
    let mut outcomes: Vec<EpisodeOutcome> = (lo..hi)
        .map(|_| EpisodeOutcome {
            discounted_return: 0.0,
            undiscounted_return: 0.0,
            steps: 0,
            trajectory: Vec::new(),
        })
        .collect();
    // Live episodes, in index order: (episode, state, stream, first action).
    let mut ids: Vec<usize> = Vec::with_capacity(hi - lo);
    let mut states: Vec<Vec<Scalar>> = Vec::with_capacity(hi - lo);
    let mut rngs: Vec<Rng> = Vec::with_capacity(hi - lo);
    let mut first: Vec<Option<usize>> = Vec::with_capacity(hi - lo);
    for i in lo..hi {
        let mut rng = stream(seed, &format!("{label}/{i}"));
        let mut s = vec![0.0; d];
        let a0 = match starts {
            Starts::Reset(_) => {
                env.reset(&mut rng, &mut s);
                None
            }
            Starts::StateActions(ss, aa) => {
                s.copy_from_slice(&ss[i]);
                Some(aa[i])
            }
        };
        if env.is_terminal(&s) {
            continue;
        }
        ids.push(i - lo);
        states.push(s);
        rngs.push(rng);
        first.push(a0);
    }
    let mut scratch = PolicyScratch::default();
    let mut actions = vec![0usize; hi - lo];
    let mut next = vec![0.0; d];
    let mut discount = 1.0;
    while !ids.is_empty() {
        let m = ids.len();
        let batch = Mat::from_fn(m, d, |r, c| states[r][c]);
        if first.iter().all(Option::is_some) {
            for (a, f) in actions.iter_mut().zip(&first) {
                *a = f.unwrap_or(0);
            }
        } else {
            policy.act(batch.as_ref(), &mut rngs, &mut scratch, &mut actions[..m]);
        }
        let mut keep = Vec::with_capacity(m);
        for r in 0..m {
            let a = actions[r];
            let (reward, done) = env.step(&states[r], a, &mut next);
            let out = &mut outcomes[ids[r]];
            out.discounted_return += discount * reward;
            out.undiscounted_return += reward;
            out.steps += 1;
            if record {
                out.trajectory.push(Step {
                    state: states[r].clone(),
                    action: a,
                    reward,
                    next_state: next.clone(),
                    done,
                });
            }
            states[r].copy_from_slice(&next);
            keep.push(!done);
        }
        first.iter_mut().for_each(|f| *f = None);
        discount *= gamma;
        retain_by(&mut ids, &keep);
        retain_by(&mut states, &keep);
        retain_by(&mut rngs, &keep);
        first.truncate(ids.len());
    }
    outcomes
}

/// Keeps the elements of `v` whose flag in `keep` is set (order preserved): drops the
/// finished rows of a lockstep batch.
pub(crate) fn retain_by<T>(v: &mut Vec<T>, keep: &[bool]) {
    let mut flags = keep.iter();
    v.retain(|_| *flags.next().unwrap_or(&false));
}

/// Monte Carlo value of `policy` from reset: the mean discounted return of `episodes`
/// episodes (SPEC 4's "online value").
pub fn mc_value(
    env: &dyn Environment,
    policy: &dyn Policy,
    episodes: usize,
    gamma: Scalar,
    seed: u64,
    label: &str,
) -> Result<Scalar> {
    if episodes == 0 {
        return Err(Error::config("episodes", "must be at least 1"));
    }
    let out = run_episodes(
        env,
        policy,
        Starts::Reset(episodes),
        gamma,
        seed,
        label,
        false,
    )?;
    Ok(out.iter().map(|o| o.discounted_return).sum::<Scalar>() / episodes as Scalar)
}

/// Ground truth `Q(s, a)` (SPEC 11): the discounted return of taking `a` at `s`, then
/// following `policy`, averaged over `repeats` rollouts (1 suffices when the
/// environment and the policy are deterministic).
#[allow(clippy::too_many_arguments)] // each argument is a distinct protocol input
pub fn ground_truth(
    env: &dyn Environment,
    policy: &dyn Policy,
    states: &[Vec<Scalar>],
    actions: &[usize],
    gamma: Scalar,
    repeats: usize,
    seed: u64,
    label: &str,
) -> Result<Vec<Scalar>> {
    let repeats = if policy.is_deterministic() {
        1
    } else {
        repeats.max(1)
    };
    let mut total = vec![0.0; states.len()];
    for k in 0..repeats {
        let out = run_episodes(
            env,
            policy,
            Starts::StateActions(states, actions),
            gamma,
            seed,
            &format!("{label}/repeat{k}"),
            false,
        )?;
        for (t, o) in total.iter_mut().zip(&out) {
            *t += o.discounted_return;
        }
    }
    Ok(total.into_iter().map(|t| t / repeats as Scalar).collect())
}
