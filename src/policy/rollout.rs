//! Lockstep rollouts of a policy on the true environment.
//!
//! Episodes run in fixed chunks of [`CHUNK`] that advance together: one batched policy
//! forward per step for the chunk's live episodes, finished ones dropping out. Chunks
//! run in parallel ([`crate::parallel`]). Episode `i` draws its reset state and every random
//! action from its own stream `(seed, "<label>/<i>")`, and chunk composition depends
//! only on episode indices, so results are byte-identical for any thread count.

use super::{Policy, PolicyScratch};
use crate::env::Environment;
use crate::parallel;
use crate::seed::{Rng, Streams};
use crate::states::{Queries, States};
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

impl EpisodeOutcome {
    /// An episode that has taken no step yet.
    fn empty() -> Self {
        EpisodeOutcome {
            discounted_return: 0.0,
            undiscounted_return: 0.0,
            steps: 0,
            trajectory: Vec::new(),
        }
    }
}

/// How episodes start.
#[derive(Clone, Copy, Debug)]
pub enum Starts<'a> {
    /// From the environment's reset distribution (drawn from each episode's stream).
    Reset(usize),
    /// From given states, each with a given first action (ground truth of Q(s, a)).
    StateActions(Queries<'a>),
}

impl Starts<'_> {
    fn len(&self) -> usize {
        match self {
            Starts::Reset(n) => *n,
            Starts::StateActions(q) => q.len(),
        }
    }
}

/// What [`run_episodes`] runs.
#[derive(Clone, Copy)]
pub struct EpisodeRequest<'a> {
    /// The environment.
    pub env: &'a dyn Environment,
    /// Who acts.
    pub policy: &'a dyn Policy,
    /// How the episodes start (and so how many there are).
    pub starts: Starts<'a>,
    /// Discount of the returns.
    pub gamma: Scalar,
    /// Episode `i` uses the stream `(streams.seed, "<streams.label>/<i>")`.
    pub streams: Streams<'a>,
    /// Whether every step is kept ([`EpisodeOutcome::trajectory`]).
    pub record: bool,
}

impl std::fmt::Debug for EpisodeRequest<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("EpisodeRequest")
            .field("starts", &self.starts)
            .field("gamma", &self.gamma)
            .field("streams", &self.streams)
            .field("record", &self.record)
            .finish_non_exhaustive()
    }
}

/// Runs the episodes of `request`, in lockstep batches.
///
/// # Errors
/// If the policy's actions or the start states do not fit the environment.
pub fn run_episodes(request: &EpisodeRequest<'_>) -> Result<Vec<EpisodeOutcome>> {
    let EpisodeRequest {
        env,
        policy,
        starts,
        gamma,
        streams,
        record,
    } = *request;
    let (seed, label) = (streams.seed, streams.label);
    if policy.n_actions() != env.n_actions() {
        return Err(Error::shape(
            "policy actions",
            env.n_actions(),
            policy.n_actions(),
        ));
    }
    if let Starts::StateActions(q) = starts {
        q.check("start states", env.state_dim(), env.n_actions())?;
    }
    let n = starts.len();
    let chunks: Vec<(usize, usize)> = (0..n)
        .step_by(CHUNK)
        .map(|s| (s, (s + CHUNK).min(n)))
        .collect();
    let run = ChunkRun {
        env,
        policy,
        starts,
        gamma,
        streams: Streams::new(seed, label),
        record,
    };
    let results = parallel::try_map(&chunks, |&(lo, hi)| run.chunk(lo, hi))?;
    Ok(results.into_iter().flatten().collect())
}

/// What every chunk of one [`run_episodes`] call shares.
struct ChunkRun<'a> {
    env: &'a dyn Environment,
    policy: &'a dyn Policy,
    starts: Starts<'a>,
    gamma: Scalar,
    streams: Streams<'a>,
    record: bool,
}

impl ChunkRun<'_> {
    /// Episodes `lo..hi` in lockstep: one batched policy call per step for the live ones.
    fn chunk(&self, lo: usize, hi: usize) -> Result<Vec<EpisodeOutcome>> {
        let env = self.env;
        let d = env.state_dim();
        let mut outcomes: Vec<EpisodeOutcome> = (lo..hi).map(|_| EpisodeOutcome::empty()).collect();
        // Live episodes, in index order: their index in the chunk, state and stream.
        let mut ids: Vec<usize> = Vec::with_capacity(hi - lo);
        let mut live = States::with_capacity(d, hi - lo);
        let mut rngs: Vec<Rng> = Vec::with_capacity(hi - lo);
        let mut actions = vec![0usize; hi - lo];
        let mut s = vec![0.0; d];
        for i in lo..hi {
            let mut rng = self.streams.item(i);
            match self.starts {
                Starts::Reset(_) => env.reset(&mut rng, &mut s),
                Starts::StateActions(q) => {
                    s.copy_from_slice(q.states.row(i));
                    actions[ids.len()] = q.actions[i];
                }
            }
            if env.is_terminal(&s) {
                continue;
            }
            ids.push(i - lo);
            live.push(&s);
            rngs.push(rng);
        }
        // The first actions are given when episodes start from (state, action) pairs.
        let mut acting = matches!(self.starts, Starts::Reset(_));
        let mut scratch = PolicyScratch::default();
        let mut next = vec![0.0; d];
        let mut keep = Vec::with_capacity(hi - lo);
        let mut discount = 1.0;
        while !ids.is_empty() {
            let m = ids.len();
            if acting {
                self.policy
                    .act(live.view(), &mut rngs, &mut scratch, &mut actions[..m])?;
            }
            acting = true;
            keep.clear();
            for r in 0..m {
                let a = actions[r];
                let (reward, done) = env.step(live.row(r), a, &mut next);
                let out = &mut outcomes[ids[r]];
                out.discounted_return += discount * reward;
                out.undiscounted_return += reward;
                out.steps += 1;
                if self.record {
                    out.trajectory.push(Step {
                        state: live.row(r).to_vec(),
                        action: a,
                        reward,
                        next_state: next.clone(),
                        done,
                    });
                }
                live.row_mut(r).copy_from_slice(&next);
                keep.push(!done);
            }
            discount *= self.gamma;
            retain_by(&mut ids, &keep);
            live.retain_rows(&keep);
            retain_by(&mut rngs, &keep);
        }
        Ok(outcomes)
    }
}

/// Keeps the elements of `v` whose flag in `keep` is set (order preserved): drops the
/// finished rows of a lockstep batch.
pub(crate) fn retain_by<T>(v: &mut Vec<T>, keep: &[bool]) {
    let mut flags = keep.iter();
    v.retain(|_| *flags.next().unwrap_or(&false));
}

/// Monte Carlo value of `policy` from reset: the mean discounted return of `episodes`
/// episodes (the "online value" of docs/method.md §4).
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
    let out = run_episodes(&EpisodeRequest {
        env,
        policy,
        starts: Starts::Reset(episodes),
        gamma,
        streams: Streams::new(seed, label),
        record: false,
    })?;
    Ok(out.iter().map(|o| o.discounted_return).sum::<Scalar>() / episodes as Scalar)
}

/// Ground truth of `(s, a)` queries: `Q(s, a)` and the episode's length.
#[derive(Clone, Debug, PartialEq)]
pub struct GroundTruth {
    /// The discounted return of taking `a` at `s`, then following the policy (mean over
    /// repeats).
    pub q: Vec<Scalar>,
    /// Steps until the episode ended (mean over repeats).
    pub steps: Vec<Scalar>,
}

/// Ground truth `Q(s, a)` (docs/method.md §11): the discounted return of taking `a` at
/// `s`, then following `policy`, averaged over `repeats` rollouts (1 suffices when the
/// environment and the policy are deterministic). Repeat `k` draws from the streams
/// `"<label>/repeat<k>"`.
pub fn ground_truth(
    env: &dyn Environment,
    policy: &dyn Policy,
    queries: Queries<'_>,
    gamma: Scalar,
    repeats: usize,
    streams: Streams<'_>,
) -> Result<Vec<Scalar>> {
    Ok(ground_truth_episodes(env, policy, queries, gamma, repeats, streams)?.q)
}

/// [`ground_truth`] with the true episodes' lengths.
pub fn ground_truth_episodes(
    env: &dyn Environment,
    policy: &dyn Policy,
    queries: Queries<'_>,
    gamma: Scalar,
    repeats: usize,
    streams: Streams<'_>,
) -> Result<GroundTruth> {
    let repeats = if policy.is_deterministic() {
        1
    } else {
        repeats.max(1)
    };
    let mut q = vec![0.0; queries.len()];
    let mut steps = vec![0.0; queries.len()];
    for k in 0..repeats {
        let label = streams.sub_label(&format!("repeat{k}"));
        let out = run_episodes(&EpisodeRequest {
            env,
            policy,
            starts: Starts::StateActions(queries),
            gamma,
            streams: Streams::new(streams.seed, &label),
            record: false,
        })?;
        for ((t, s), o) in q.iter_mut().zip(&mut steps).zip(&out) {
            *t += o.discounted_return;
            *s += o.steps as Scalar;
        }
    }
    let n = repeats as Scalar;
    Ok(GroundTruth {
        q: q.into_iter().map(|t| t / n).collect(),
        steps: steps.into_iter().map(|s| s / n).collect(),
    })
}
