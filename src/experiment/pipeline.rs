//! One environment's run of the evaluation protocol (SPEC 11), stage by stage: logged
//! data, model-based and FQE ensembles, evaluation tuples with ground truth, member
//! predictions, and per-pair errors of FQE, MB, AVG and SSW.
//!
//! Fitted ensembles are written to the output directory under a key hashed from
//! everything that produced them (configuration, seeds, identities): a rerun reuses an
//! artifact whose key matches and refits anything whose key does not, so an
//! interrupted run resumes and a changed configuration never reuses a stale fit.

use std::path::{Path, PathBuf};
use std::time::Instant;

use faer::Mat;
use rand::seq::SliceRandom;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::config::ExperimentConfig;
use crate::artifact::{load_json, save_json};
use crate::combine::{Ensemble, MethodPredictions, SswConfig, combine};
use crate::data::{DataSummary, Dataset, collect};
use crate::env::EnvId;
use crate::ope::{FqeData, FqeEnsemble, MbeEnsemble, StopReason, fqe_split, mbe_split};
use crate::policy::fixtures::PolicyFixture;
use crate::policy::rollout::ground_truth;
use crate::seed::stream;
use crate::{Error, Result, Scalar};

/// The five policies of an environment.
pub const ROLES: [&str; 5] = ["b1", "b2", "e1", "e2", "e3"];

/// Progress hooks: one stage at a time, `total` units each.
pub trait Progress: Sync {
    /// A stage starts.
    fn stage(&self, name: &str, total: usize);
    /// One unit of the current stage finished.
    fn advance(&self);
}

/// A [`Progress`] that shows nothing.
#[derive(Debug, Default)]
pub struct Silent;

impl Progress for Silent {
    fn stage(&self, _: &str, _: usize) {}
    fn advance(&self) {}
}

/// `v(pi_e)`: the mean over reset states of `sum_a pi_e(a | s0) Q(s0, a)`, true and
/// estimated.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PolicyValues {
    /// From ground-truth Q.
    pub truth: Scalar,
    /// From the FQE ensemble median.
    pub fqe: Scalar,
    /// From the model-based ensemble median.
    pub mb: Scalar,
    /// From `(FQE + MB) / 2`.
    pub avg: Scalar,
    /// From SSW.
    pub ssw: Scalar,
}

/// Mean absolute errors of one pair.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PairErrors {
    /// FQE ensemble median.
    pub fqe: Scalar,
    /// Model-based ensemble median.
    pub mb: Scalar,
    /// `(FQE + MB) / 2`.
    pub avg: Scalar,
    /// Soft stability weighting.
    pub ssw: Scalar,
}

/// Everything computed for one (behavior data, evaluation policy) pair.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PairResult {
    /// Behavior role (`b1`, `b2`).
    pub behavior: String,
    /// Evaluation role.
    pub policy: String,
    /// Evaluation tuples' states.
    pub states: Vec<Vec<Scalar>>,
    /// Evaluation tuples' actions.
    pub actions: Vec<usize>,
    /// Ground truth per tuple.
    pub truth: Vec<Scalar>,
    /// FQE member predictions, `members x tuples`.
    pub fqe: Vec<Vec<Scalar>>,
    /// Model-based member predictions, `members x tuples`.
    pub mb: Vec<Vec<Scalar>>,
    /// SSW estimate per tuple.
    pub ssw: Vec<Scalar>,
    /// FQE's instability `u` per tuple (SPEC 9).
    pub u_fqe: Vec<Scalar>,
    /// The model-based method's instability per tuple.
    pub u_mb: Vec<Scalar>,
    /// Mean absolute errors.
    pub mae: PairErrors,
    /// Policy value `v(pi_e)` over the reset states (SPEC 11, beyond the paper).
    pub values: PolicyValues,
    /// Per FQE member: why and when it stopped.
    pub fqe_stops: Vec<(StopReason, usize)>,
    /// Per model-based member: share of predicted rewards clamped on the tuples.
    pub mb_clamped_share: Vec<Scalar>,
}

/// One environment's results.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EnvRun {
    /// The environment.
    pub env: EnvId,
    /// The configuration.
    pub config: ExperimentConfig,
    /// The master seed.
    pub seed: u64,
    /// Table 4 statistics of each behavior data set.
    pub data: Vec<(String, DataSummaryRecord)>,
    /// The eight pairs.
    pub pairs: Vec<PairResult>,
    /// Wall time per stage, seconds.
    pub timings: Vec<(String, Scalar)>,
    /// How many ensembles were loaded from earlier runs instead of fitted.
    pub reused: usize,
}

/// Serializable form of [`DataSummary`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DataSummaryRecord {
    /// Transitions.
    pub transitions: usize,
    /// Episodes.
    pub episodes: usize,
    /// Mean steps per episode.
    pub mean_steps: Scalar,
    /// Mean undiscounted return per episode.
    pub mean_return: Scalar,
    /// `(reward, share)` pairs.
    pub reward_shares: Vec<(Scalar, Scalar)>,
}

impl From<DataSummary> for DataSummaryRecord {
    fn from(s: DataSummary) -> Self {
        DataSummaryRecord {
            transitions: s.transitions,
            episodes: s.episodes,
            mean_steps: s.mean_steps,
            mean_return: s.mean_return,
            reward_shares: s.reward_shares,
        }
    }
}

/// The (reset state, action) queries of a policy value: each state with every action
/// the policy takes with positive probability, weighted by that probability.
struct ValueSet {
    n_states: usize,
    states: Vec<Vec<Scalar>>,
    actions: Vec<usize>,
    weights: Vec<Scalar>,
    truth: Vec<Scalar>,
}

fn value_set(
    env: &dyn crate::env::Environment,
    policy: &dyn crate::policy::Policy,
    config: &ExperimentConfig,
    seed: u64,
    label: &str,
) -> Result<ValueSet> {
    let (d, n_act) = (env.state_dim(), env.n_actions());
    let n = config.tuples;
    let mut rng = stream(seed, &format!("{label}/reset"));
    let starts: Vec<Vec<Scalar>> = (0..n)
        .map(|_| {
            let mut s = vec![0.0; d];
            env.reset(&mut rng, &mut s);
            s
        })
        .collect();
    let mut probs = vec![0.0; n * n_act];
    let m = Mat::from_fn(n, d, |i, j| starts[i][j]);
    policy.probabilities(
        m.as_ref(),
        &mut crate::policy::PolicyScratch::default(),
        &mut probs,
    );
    let (mut states, mut actions, mut weights) = (Vec::new(), Vec::new(), Vec::new());
    for (i, s) in starts.iter().enumerate() {
        for a in 0..n_act {
            let w = probs[i * n_act + a];
            if w > 0.0 {
                states.push(s.clone());
                actions.push(a);
                weights.push(w);
            }
        }
    }
    let truth = ground_truth(
        env,
        policy,
        &states,
        &actions,
        config.gamma,
        config.truth_repeats,
        seed,
        &format!("{label}/truth"),
    )?;
    Ok(ValueSet {
        n_states: n,
        states,
        actions,
        weights,
        truth,
    })
}

/// An evaluation policy's tuples and their ground truth.
struct TupleSet {
    states: Vec<Vec<Scalar>>,
    actions: Vec<usize>,
    truth: Vec<Scalar>,
}

/// A saved artifact with the key of what produced it.
#[derive(Serialize, Deserialize)]
struct Keyed<T> {
    key: String,
    value: T,
}

/// FNV-1a of a JSON rendering: the key of an artifact's inputs.
fn key_of<T: Serialize>(inputs: &T) -> Result<String> {
    let text =
        serde_json::to_string(inputs).map_err(|e| Error::input("artifact key", e.to_string()))?;
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in text.as_bytes() {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    Ok(format!("{h:016x}"))
}

/// Loads the artifact at `path` if its key matches, else computes, saves and returns it.
fn cached<T, F>(
    path: Option<PathBuf>,
    key: &str,
    reused: &std::sync::atomic::AtomicUsize,
    make: F,
) -> Result<T>
where
    T: Serialize + serde::de::DeserializeOwned,
    F: FnOnce() -> Result<T>,
{
    if let Some(p) = &path
        && p.exists()
        && let Ok(k) = load_json::<Keyed<T>>(p)
        && k.key == key
    {
        reused.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        return Ok(k.value);
    }
    let value = make()?;
    if let Some(p) = &path {
        let keyed = Keyed {
            key: key.to_string(),
            value,
        };
        save_json(p, &keyed)?;
        return Ok(keyed.value);
    }
    Ok(value)
}

/// Draws `n` distinct transitions of `data` (all of them when there are fewer).
fn draw(data: &Dataset, n: usize, seed: u64, label: &str) -> (Vec<Vec<Scalar>>, Vec<usize>) {
    let mut idx: Vec<usize> = (0..data.len()).collect();
    idx.shuffle(&mut stream(seed, label));
    idx.truncate(n);
    (
        idx.iter().map(|&i| data.state(i).to_vec()).collect(),
        idx.iter().map(|&i| data.actions[i]).collect(),
    )
}

/// SSW of the FQE and model-based member predictions (`members x tuples`) on queries,
/// with quantiles from the same methods' predictions on the reference set.
fn ssw_of(
    ref_fqe: &Mat<Scalar>,
    q_fqe: &Mat<Scalar>,
    ref_mb: &Mat<Scalar>,
    q_mb: &Mat<Scalar>,
    c: Scalar,
) -> Result<crate::combine::Combined> {
    let methods = [("fqe", ref_fqe, q_fqe), ("mb", ref_mb, q_mb)]
        .iter()
        .map(|(m, r, q)| {
            Ok(MethodPredictions {
                name: m.to_string(),
                reference: Ensemble::from_members_by_tuples(&format!("{m} reference"), r.as_ref())?,
                query: Ensemble::from_members_by_tuples(&format!("{m} query"), q.as_ref())?,
            })
        })
        .collect::<Result<Vec<_>>>()?;
    combine(&methods, &SswConfig { c })
}

fn rows(m: &Mat<Scalar>) -> Vec<Vec<Scalar>> {
    (0..m.nrows())
        .map(|k| (0..m.ncols()).map(|i| m[(k, i)]).collect())
        .collect()
}

/// Mean absolute error of estimates against ground truth.
pub(crate) fn mae(est: &[Scalar], truth: &[Scalar]) -> Scalar {
    est.iter()
        .zip(truth)
        .map(|(e, t)| (e - t).abs())
        .sum::<Scalar>()
        / truth.len().max(1) as Scalar
}

/// Per-tuple median of member predictions given as rows (`members x tuples`).
pub(crate) fn medians(members: &[Vec<Scalar>]) -> Vec<Scalar> {
    let n = members.first().map_or(0, Vec::len);
    let mut buf = vec![0.0; members.len()];
    (0..n)
        .map(|i| {
            for (b, m) in buf.iter_mut().zip(members) {
                *b = m[i];
            }
            crate::combine::stats::sort(&mut buf);
            crate::combine::stats::median_sorted(&buf)
        })
        .collect()
}

/// Runs the protocol for one environment. Policies are read from
/// `fixtures/<env>/<role>.json`; fitted ensembles go to `out/<env>/` when `out` is given.
pub fn run_env(
    env_id: EnvId,
    config: &ExperimentConfig,
    fixtures: &Path,
    out: Option<&Path>,
    seed: u64,
    progress: &dyn Progress,
) -> Result<EnvRun> {
    config.check()?;
    let env = env_id.env();
    let name = env_id.name();
    let mut timings = Vec::new();
    let reused = std::sync::atomic::AtomicUsize::new(0);
    let art = |file: String| out.map(|o| o.join(name).join(file));
    let policies: Vec<PolicyFixture> = ROLES
        .iter()
        .map(|r| PolicyFixture::load(&fixtures.join(name).join(format!("{r}.json"))))
        .collect::<Result<_>>()?;
    let policy = |role: &str| &policies[ROLES.iter().position(|r| *r == role).unwrap_or(0)];

    // Logged data.
    let t = Instant::now();
    progress.stage("logged data", 2);
    let data: Vec<Dataset> = ["b1", "b2"]
        .iter()
        .map(|b| {
            let d = collect(
                env,
                &policy(b).policy,
                config.episodes,
                seed,
                &format!("data/{name}/{b}"),
            );
            progress.advance();
            d
        })
        .collect::<Result<_>>()?;
    timings.push(("data".to_string(), t.elapsed().as_secs_f64()));

    // Model-based ensembles, one per data set.
    let t = Instant::now();
    progress.stage("model-based fits (data sets)", 2);
    let mbe: Vec<MbeEnsemble> = ["b1", "b2"]
        .par_iter()
        .zip(&data)
        .map(|(b, d)| {
            let identity = format!("mbe/{name}/{b}");
            // The key covers the behavior policy itself: retrained fixtures refit.
            let key = key_of(&(
                &identity,
                seed,
                config.episodes,
                &config.mbe,
                config.members,
                &policy(b).policy,
            ))?;
            let e = cached(art(format!("mbe-{b}.json")), &key, &reused, || {
                let (train, val) = mbe_split(d, config.mbe.val_fraction, seed)?;
                MbeEnsemble::fit(
                    &train,
                    &val,
                    env,
                    &config.mbe,
                    config.members,
                    seed,
                    &identity,
                )
            });
            progress.advance();
            e
        })
        .collect::<Result<_>>()?;
    timings.push(("model-based fits".to_string(), t.elapsed().as_secs_f64()));

    // FQE ensembles, one per pair.
    let pairs: Vec<(usize, &str)> = [(0, "b1"), (1, "b2")]
        .iter()
        .flat_map(|&(k, b)| [b, "e1", "e2", "e3"].map(|p| (k, p)))
        .collect();
    let t = Instant::now();
    progress.stage("FQE fits (pairs)", pairs.len());
    let scaler = env.scaler();
    let splits: Vec<(Dataset, Dataset)> = data
        .iter()
        .map(|d| fqe_split(d, config.fqe_val_episodes))
        .collect::<Result<_>>()?;
    let fqe: Vec<FqeEnsemble> = pairs
        .par_iter()
        .map(|&(k, p)| {
            let b = ["b1", "b2"][k];
            let identity = format!("fqe/{name}/{b}/{p}");
            let key = key_of(&(
                (&identity, seed, config.episodes, config.fqe_val_episodes),
                (&config.fqe, config.members),
                (&policy(b).policy, &policy(p).policy),
            ))?;
            let e = cached(art(format!("fqe-{b}-{p}.json")), &key, &reused, || {
                let pe = &policy(p).policy;
                let train = FqeData::new(&splits[k].0, &scaler, pe)?;
                let val = FqeData::new(&splits[k].1, &scaler, pe)?;
                FqeEnsemble::fit(
                    &train,
                    &val,
                    &scaler,
                    &config.fqe,
                    config.members,
                    seed,
                    &identity,
                )
            });
            progress.advance();
            e
        })
        .collect::<Result<_>>()?;
    timings.push(("FQE fits".to_string(), t.elapsed().as_secs_f64()));

    // Evaluation tuples and ground truth, per evaluation policy.
    let t = Instant::now();
    progress.stage("tuples and ground truth", ROLES.len());
    let tuples: Vec<TupleSet> = ROLES
        .par_iter()
        .map(|&p| {
            let pe = &policy(p).policy;
            let d = collect(
                env,
                pe,
                config.tuple_episodes,
                seed,
                &format!("tuples/{name}/{p}"),
            )?;
            let (s, a) = draw(&d, config.tuples, seed, &format!("tuples/{name}/{p}/draw"));
            let truth = ground_truth(
                env,
                pe,
                &s,
                &a,
                config.gamma,
                config.truth_repeats,
                seed,
                &format!("truth/{name}/{p}"),
            )?;
            progress.advance();
            Ok(TupleSet {
                states: s,
                actions: a,
                truth,
            })
        })
        .collect::<Result<_>>()?;
    let value_sets: Vec<ValueSet> = ROLES
        .par_iter()
        .map(|&p| {
            value_set(
                env,
                &policy(p).policy,
                config,
                seed,
                &format!("values/{name}/{p}"),
            )
        })
        .collect::<Result<_>>()?;
    timings.push(("ground truth".to_string(), t.elapsed().as_secs_f64()));

    // Predictions on tuples and reference sets, and the combination.
    let t = Instant::now();
    progress.stage("predictions", pairs.len());
    let references: Vec<(Vec<Vec<Scalar>>, Vec<usize>)> = splits
        .iter()
        .enumerate()
        .map(|(k, (train, _))| {
            draw(
                train,
                config.reference,
                seed,
                &format!("reference/{name}/b{}", k + 1),
            )
        })
        .collect();
    let results: Vec<PairResult> = pairs
        .par_iter()
        .zip(&fqe)
        .map(|(&(k, p), fqe_ens)| {
            let b = ["b1", "b2"][k];
            let pe = &policy(p).policy;
            let set = &tuples[ROLES.iter().position(|r| *r == p).unwrap_or(0)];
            let (states, actions, truth) = (&set.states, &set.actions, &set.truth);
            let (ref_s, ref_a) = &references[k];
            let as_mat = |s: &[Vec<Scalar>]| Mat::from_fn(s.len(), env.state_dim(), |i, j| s[i][j]);
            let q_fqe = fqe_ens.predict(as_mat(states).as_ref(), actions)?;
            let r_fqe = fqe_ens.predict(as_mat(ref_s).as_ref(), ref_a)?;
            let label = format!("mb/{name}/{b}/{p}");
            let q_mb = mbe[k].predict(env, pe, states, actions, config.gamma, seed, &label)?;
            let r_mb = mbe[k].predict(
                env,
                pe,
                ref_s,
                ref_a,
                config.gamma,
                seed,
                &format!("{label}/reference"),
            )?;
            let combined = ssw_of(&r_fqe, &q_fqe, &r_mb.q, &q_mb.q, config.c)?;
            let u_fqe = combined.methods[0].instability.clone();
            let u_mb = combined.methods[1].instability.clone();
            let ssw = combined.estimate;
            // Policy value over the reset states: every action the policy can take there.
            let vs = &value_sets[ROLES.iter().position(|r| *r == p).unwrap_or(0)];
            let v_fqe = fqe_ens.predict(as_mat(&vs.states).as_ref(), &vs.actions)?;
            let v_mb = mbe[k].predict(
                env,
                pe,
                &vs.states,
                &vs.actions,
                config.gamma,
                seed,
                &format!("{label}/values"),
            )?;
            let v_ssw = ssw_of(&r_fqe, &v_fqe, &r_mb.q, &v_mb.q, config.c)?.estimate;
            let (v_fqe_med, v_mb_med) = (medians(&rows(&v_fqe)), medians(&rows(&v_mb.q)));
            let weigh = |q: &dyn Fn(usize) -> Scalar| -> Scalar {
                vs.weights
                    .iter()
                    .enumerate()
                    .map(|(i, w)| w * q(i))
                    .sum::<Scalar>()
                    / vs.n_states as Scalar
            };
            let values = PolicyValues {
                truth: weigh(&|i| vs.truth[i]),
                fqe: weigh(&|i| v_fqe_med[i]),
                mb: weigh(&|i| v_mb_med[i]),
                avg: weigh(&|i| 0.5 * (v_fqe_med[i] + v_mb_med[i])),
                ssw: weigh(&|i| v_ssw[i]),
            };
            let (fqe_rows, mb_rows) = (rows(&q_fqe), rows(&q_mb.q));
            let (fqe_med, mb_med) = (medians(&fqe_rows), medians(&mb_rows));
            let avg: Vec<Scalar> = fqe_med
                .iter()
                .zip(&mb_med)
                .map(|(a, b)| 0.5 * (a + b))
                .collect();
            progress.advance();
            Ok(PairResult {
                behavior: b.to_string(),
                policy: p.to_string(),
                states: states.clone(),
                actions: actions.clone(),
                truth: truth.clone(),
                fqe: fqe_rows,
                mb: mb_rows,
                mae: PairErrors {
                    fqe: mae(&fqe_med, truth),
                    mb: mae(&mb_med, truth),
                    avg: mae(&avg, truth),
                    ssw: mae(&ssw, truth),
                },
                ssw,
                u_fqe,
                u_mb,
                values,
                fqe_stops: fqe_ens
                    .members
                    .iter()
                    .map(|m| (m.reason, m.stopped_at))
                    .collect(),
                mb_clamped_share: q_mb.clamped_share,
            })
        })
        .collect::<Result<_>>()?;
    timings.push(("predictions".to_string(), t.elapsed().as_secs_f64()));

    Ok(EnvRun {
        env: env_id,
        config: config.clone(),
        seed,
        data: ["b1", "b2"]
            .iter()
            .zip(&data)
            .map(|(b, d)| (b.to_string(), d.summary().into()))
            .collect(),
        pairs: results,
        timings,
        reused: reused.load(std::sync::atomic::Ordering::Relaxed),
    })
}
