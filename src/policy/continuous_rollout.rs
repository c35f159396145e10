//! Lockstep rollouts of a continuous-action policy on a true environment, as
//! [`super::rollout`] runs discrete ones: chunks of [`CHUNK`] episodes advancing together,
//! one batched policy call per step, chunks in parallel. Episode `i` draws its reset
//! state and its policy's noise from its own stream `(seed, "<label>/<i>")`, and chunks
//! depend only on episode indices, so results are byte-identical for any thread count.

use super::PolicyScratch;
use super::actor::ContinuousPolicy;
use super::rollout::{CHUNK, retain_by};
use crate::env::ContinuousEnvironment;
use crate::parallel;
use crate::seed::{Rng, Streams};
use crate::states::States;
use crate::{Error, Result, Scalar};

/// One recorded step of a continuous-action episode.
#[derive(Clone, Debug, PartialEq)]
pub struct ContinuousStep {
    /// State before the step.
    pub state: Vec<Scalar>,
    /// Action taken, one value per dimension.
    pub action: Vec<Scalar>,
    /// Reward received.
    pub reward: Scalar,
    /// State after the step.
    pub next_state: Vec<Scalar>,
    /// Whether `next_state` is terminal.
    pub done: bool,
}

/// What one continuous-action episode produced.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct ContinuousOutcome {
    /// `sum_t gamma^t r_t`.
    pub discounted_return: Scalar,
    /// Number of steps taken.
    pub steps: usize,
    /// The steps, when recording was asked for (else empty).
    pub trajectory: Vec<ContinuousStep>,
}

/// What [`run_continuous_episodes`] runs: `episodes` from reset.
#[derive(Clone, Copy)]
pub struct ContinuousRequest<'a> {
    /// The environment.
    pub env: &'a dyn ContinuousEnvironment,
    /// Who acts.
    pub policy: &'a dyn ContinuousPolicy,
    /// Number of episodes.
    pub episodes: usize,
    /// Discount of the returns.
    pub gamma: Scalar,
    /// Episode `i` uses the stream `(streams.seed, "<streams.label>/<i>")`.
    pub streams: Streams<'a>,
    /// Whether every step is kept ([`ContinuousOutcome::trajectory`]).
    pub record: bool,
}

/// Runs the episodes of `request` from reset, in lockstep batches.
///
/// # Errors
/// If the policy's action width is not the environment's, or the policy fails.
pub fn run_continuous_episodes(request: &ContinuousRequest<'_>) -> Result<Vec<ContinuousOutcome>> {
    let k = request.env.action_width();
    if request.env.action_space().as_box().is_none() || request.policy.action_dim() != k {
        return Err(Error::shape(
            "policy action dimensions",
            k,
            request.policy.action_dim(),
        ));
    }
    let n = request.episodes;
    let chunks: Vec<(usize, usize)> = (0..n)
        .step_by(CHUNK)
        .map(|s| (s, (s + CHUNK).min(n)))
        .collect();
    let results = parallel::try_map(&chunks, |&(lo, hi)| chunk(request, lo, hi))?;
    Ok(results.into_iter().flatten().collect())
}

/// Episodes `lo..hi` in lockstep.
fn chunk(request: &ContinuousRequest<'_>, lo: usize, hi: usize) -> Result<Vec<ContinuousOutcome>> {
    let env = request.env;
    let (d, k) = (env.state_dim(), env.action_width());
    let mut outcomes = vec![ContinuousOutcome::default(); hi - lo];
    let mut ids: Vec<usize> = Vec::with_capacity(hi - lo);
    let mut live = States::with_capacity(d, hi - lo);
    let mut rngs: Vec<Rng> = Vec::with_capacity(hi - lo);
    let mut s = vec![0.0; d];
    for i in lo..hi {
        let mut rng = request.streams.item(i);
        env.reset(&mut rng, &mut s);
        if !env.is_terminal(&s) {
            ids.push(i - lo);
            live.push(&s);
            rngs.push(rng);
        }
    }
    let mut scratch = PolicyScratch::default();
    let mut actions = vec![0.0; (hi - lo) * k];
    let (mut next, mut keep, mut discount) = (vec![0.0; d], Vec::with_capacity(hi - lo), 1.0);
    while !ids.is_empty() {
        let m = ids.len();
        request
            .policy
            .act(live.view(), &mut rngs, &mut scratch, &mut actions[..m * k])?;
        keep.clear();
        for r in 0..m {
            let a = &actions[r * k..(r + 1) * k];
            let (reward, done) = env.step(live.row(r), a, &mut next);
            let out = &mut outcomes[ids[r]];
            out.discounted_return += discount * reward;
            out.steps += 1;
            if request.record {
                out.trajectory.push(ContinuousStep {
                    state: live.row(r).to_vec(),
                    action: a.to_vec(),
                    reward,
                    next_state: next.clone(),
                    done,
                });
            }
            live.row_mut(r).copy_from_slice(&next);
            keep.push(!done);
        }
        discount *= request.gamma;
        retain_by(&mut ids, &keep);
        live.retain_rows(&keep);
        retain_by(&mut rngs, &keep);
    }
    Ok(outcomes)
}

/// Monte Carlo value of a continuous-action `policy` from reset: the mean discounted
/// return of `episodes` episodes.
///
/// # Errors
/// If `episodes` is 0, or as [`run_continuous_episodes`].
pub fn continuous_mc_value(
    env: &dyn ContinuousEnvironment,
    policy: &dyn ContinuousPolicy,
    episodes: usize,
    gamma: Scalar,
    streams: Streams<'_>,
) -> Result<Scalar> {
    if episodes == 0 {
        return Err(Error::config("episodes", "must be at least 1"));
    }
    let out = run_continuous_episodes(&ContinuousRequest {
        env,
        policy,
        episodes,
        gamma,
        streams,
        record: false,
    })?;
    Ok(out.iter().map(|o| o.discounted_return).sum::<Scalar>() / episodes as Scalar)
}
