//! One environment's run of the evaluation protocol (SPEC 11), stage by stage: logged
//! data; model-based and FQE members (FQE also without its stopping rule, for the
//! ablation); evaluation tuples, policy-value queries and their ground truth; the
//! model-based members' rollouts (recording the first `k_max` steps for SSWPR, then
//! every member's `Q_MB` at every partial-rollout state); and per pair FQE, MB, AVG,
//! SSW, SSWPR with the `c`, `k` and stopping-rule ablations.
//!
//! Every finished artifact goes through the [`Store`]: data sets, each fitted member,
//! each evaluation policy's query sets and each pair's model-based predictions, keyed
//! by everything that produced them, so an interrupted run resumes and a changed
//! configuration never reuses a stale result. (FQE predictions and the combinations
//! are recomputed: they take well under a second.)

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::artifacts::{Store, key_of};
use super::combination::{Combination, MethodMatrices, RolloutIndex, combination};
use super::config::ExperimentConfig;
use super::model_rollouts::{MbPredictionSet, QuerySets, mat, mb_prediction_set, rows, states_mat};
use super::queries::{TupleSet, ValueSet, draw, tuple_set, value_set};
use crate::data::{DataSummary, Dataset, collect};
use crate::env::{EnvId, Environment};
use crate::ope::{
    FqeData, FqeEnsemble, FqeMember, MbeEnsemble, MbeMember, StopReason, StopRule, fqe_split,
    mbe_split,
};
use crate::policy::fixtures::PolicyFixture;
use crate::{Result, Scalar};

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

/// `v(pi_e)`: the mean over reset states of `Q(s0, pi_e(s0))` (SPEC 11), true and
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
    /// SSW via partial rollouts.
    pub sswpr: Scalar,
}

/// One ablation of a pair (Table 8): the estimates under a changed setting.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Ablation {
    /// What changed: `c = 0.15`, `k = 3`, `FQE rule none`, ...
    pub name: String,
    /// FQE median per tuple (differs from the main run only without the stopping rule).
    pub fqe: Vec<Scalar>,
    /// SSW per tuple.
    pub ssw: Vec<Scalar>,
    /// SSWPR per tuple.
    pub sswpr: Vec<Scalar>,
    /// Mean absolute errors (MB is the main run's).
    pub mae: PairErrors,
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
    /// SSWPR estimate per tuple (horizon `config.sswpr_k`).
    pub sswpr: Vec<Scalar>,
    /// SSWPR's step weights `w_t`, averaged over the tuples.
    pub sswpr_weights: Vec<Scalar>,
    /// FQE's instability `u` per tuple (SPEC 9).
    pub u_fqe: Vec<Scalar>,
    /// The model-based method's instability per tuple.
    pub u_mb: Vec<Scalar>,
    /// Mean absolute errors.
    pub mae: PairErrors,
    /// The ablations of SPEC 11, in configuration order: each `c`, each `k`, then FQE
    /// without its stopping rule.
    pub ablations: Vec<Ablation>,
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
    /// Artifacts loaded from earlier runs instead of computed.
    pub reused: usize,
    /// Artifacts computed by this run.
    pub computed: usize,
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

fn average(a: &[Scalar], b: &[Scalar]) -> Vec<Scalar> {
    a.iter().zip(b).map(|(x, y)| 0.5 * (x + y)).collect()
}

/// A stage's wall time, recorded when the stage ends.
struct Stages<'a> {
    progress: &'a dyn Progress,
    timings: Vec<(String, Scalar)>,
}

impl Stages<'_> {
    fn run<T>(&mut self, name: &str, total: usize, f: impl FnOnce() -> Result<T>) -> Result<T> {
        let t = Instant::now();
        self.progress.stage(name, total);
        let out = f()?;
        self.timings
            .push((name.to_string(), t.elapsed().as_secs_f64()));
        Ok(out)
    }
}

/// Runs the protocol for one environment. Policies are read from
/// `fixtures/<env>/<role>.json`; artifacts go to `out/<env>/` when `out` is given.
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
    let store = Store::new(out.map(|o| o.join(name)).as_deref());
    let mut stages = Stages {
        progress,
        timings: Vec::new(),
    };
    let n_mem = config.members;
    let k_max = config.k_max();
    let policies: Vec<PolicyFixture> = ROLES
        .iter()
        .map(|r| PolicyFixture::load(&fixtures.join(name).join(format!("{r}.json"))))
        .collect::<Result<_>>()?;
    let policy = |role: &str| &policies[ROLES.iter().position(|r| *r == role).unwrap_or(0)];
    let behaviors = ["b1", "b2"];
    let pairs: Vec<(usize, &str)> = behaviors
        .iter()
        .enumerate()
        .flat_map(|(k, &b)| [b, "e1", "e2", "e3"].map(|p| (k, p)))
        .collect();

    // Logged data, keyed by the behavior policy itself: retrained fixtures recollect.
    let data_keys: Vec<String> = behaviors
        .iter()
        .map(|b| {
            key_of(&(
                format!("data/{name}/{b}"),
                seed,
                config.episodes,
                &policy(b).policy,
            ))
        })
        .collect::<Result<_>>()?;
    let data: Vec<Dataset> = stages.run("logged data", 2, || {
        behaviors
            .iter()
            .zip(&data_keys)
            .map(|(b, key)| {
                let csv: String = store.get_or(&format!("data-{b}"), key, || {
                    let d = collect(
                        env,
                        &policy(b).policy,
                        config.episodes,
                        seed,
                        &format!("data/{name}/{b}"),
                    )?;
                    Ok(d.to_csv())
                })?;
                progress.advance();
                Dataset::from_csv(&csv, &format!("data-{b}"), Some(env.n_actions()))
            })
            .collect()
    })?;

    // Model-based members, per data set.
    let mbe_keys: Vec<String> = (0..2)
        .map(|k| key_of(&(&data_keys[k], &config.mbe, "mbe")))
        .collect::<Result<_>>()?;
    let mbe: Vec<MbeEnsemble> = stages.run("model-based fits (members)", 2 * n_mem, || {
        let splits: Vec<(Dataset, Dataset)> = data
            .iter()
            .map(|d| mbe_split(d, config.mbe.val_fraction, seed))
            .collect::<Result<_>>()?;
        let members: Vec<MbeMember> = (0..2 * n_mem)
            .into_par_iter()
            .map(|t| {
                let (k, m) = (t / n_mem, t % n_mem);
                let b = behaviors[k];
                let identity = format!("mbe/{name}/{b}");
                let key = key_of(&(&mbe_keys[k], m))?;
                let member = store.get_or(&format!("mbe-{b}-m{m}"), &key, || {
                    let (train, val) = &splits[k];
                    MbeEnsemble::fit_member(train, val, env, &config.mbe, seed, &identity, m)
                })?;
                progress.advance();
                Ok(member)
            })
            .collect::<Result<_>>()?;
        let mut it = members.into_iter();
        (0..2)
            .map(|_| MbeEnsemble::from_members(it.by_ref().take(n_mem).collect()))
            .collect()
    })?;

    // FQE members per pair, with the paper's stopping rule and (ablation) without: one
    // training run per member serves both (the rules only choose when to stop).
    let mut rules = vec![config.fqe.rule];
    if config.ablation_fqe_no_rule && config.fqe.rule != StopRule::None {
        rules.push(StopRule::None);
    }
    let fqe_keys: Vec<String> = pairs
        .iter()
        .map(|&(k, p)| {
            let cfg = crate::ope::FqeConfig {
                rule: StopRule::Paper,
                ..config.fqe.clone()
            };
            key_of(&(
                (&data_keys[k], config.fqe_val_episodes, &rules),
                &cfg,
                &policy(p).policy,
            ))
        })
        .collect::<Result<_>>()?;
    let scaler = env.scaler();
    // FQE's splits: fitting data for the members, and the source of SSW's reference sets.
    let fqe_splits: Vec<(Dataset, Dataset)> = data
        .iter()
        .map(|d| fqe_split(d, config.fqe_val_episodes))
        .collect::<Result<_>>()?;
    let splits = &fqe_splits;
    let fqe: Vec<Vec<FqeEnsemble>> = stages.run(
        "FQE fits (members; each also without the stopping rule)",
        pairs.len() * n_mem,
        || {
            pairs
                .par_iter()
                .enumerate()
                .map(|(pi, &(k, p))| {
                    let b = behaviors[k];
                    let identity = format!("fqe/{name}/{b}/{p}");
                    // Fitting data (next-action probabilities under pi_e), built by the
                    // first member that has to be fitted and shared by the rest.
                    let fit_data: Mutex<Option<Arc<(FqeData, FqeData)>>> = Mutex::new(None);
                    let get_data = || -> Result<Arc<(FqeData, FqeData)>> {
                        let mut guard = fit_data.lock().unwrap_or_else(|e| e.into_inner());
                        if let Some(d) = guard.as_ref() {
                            return Ok(Arc::clone(d));
                        }
                        let pe = &policy(p).policy;
                        let d = Arc::new((
                            FqeData::new(&splits[k].0, &scaler, pe)?,
                            FqeData::new(&splits[k].1, &scaler, pe)?,
                        ));
                        *guard = Some(Arc::clone(&d));
                        Ok(d)
                    };
                    let per_member: Vec<Vec<FqeMember>> = (0..n_mem)
                        .into_par_iter()
                        .map(|m| {
                            let key = key_of(&(&fqe_keys[pi], m))?;
                            let fits = store.get_or(&format!("fqe-{b}-{p}-m{m}"), &key, || {
                                let d = get_data()?;
                                FqeEnsemble::fit_member_rules(
                                    &d.0,
                                    &d.1,
                                    &config.fqe,
                                    &rules,
                                    (seed, &identity, m),
                                )
                            })?;
                            progress.advance();
                            Ok(fits)
                        })
                        .collect::<Result<_>>()?;
                    (0..rules.len())
                        .map(|r| {
                            let members = per_member.iter().map(|f| f[r].clone()).collect();
                            FqeEnsemble::from_members(scaler.clone(), members)
                        })
                        .collect()
                })
                .collect()
        },
    )?;

    // Evaluation tuples and policy-value queries with ground truth, per policy.
    let query_key = |p: &str| -> Result<String> {
        key_of(&(
            (name, p, seed),
            (config.tuple_episodes, config.tuples, config.truth_repeats),
            config.gamma,
            &policy(p).policy,
        ))
    };
    let queries: Vec<(TupleSet, ValueSet)> =
        stages.run("tuples and ground truth", ROLES.len(), || {
            ROLES
                .par_iter()
                .map(|&p| {
                    let key = query_key(p)?;
                    let pe = &policy(p).policy;
                    let out = store.get_or(&format!("queries-{p}"), &key, || {
                        let t = tuple_set(
                            env,
                            pe,
                            config,
                            seed,
                            &format!("tuples/{name}/{p}"),
                            &format!("truth/{name}/{p}"),
                        )?;
                        let v = value_set(env, pe, config, seed, &format!("values/{name}/{p}"))?;
                        Ok((t, v))
                    })?;
                    progress.advance();
                    Ok(out)
                })
                .collect()
        })?;
    let query = |p: &str| &queries[ROLES.iter().position(|r| *r == p).unwrap_or(0)];

    // SSW's reference sets, from each behavior data's FQE training split.
    let references: Vec<(Vec<Vec<Scalar>>, Vec<usize>)> = fqe_splits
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

    // Model-based predictions per pair: tuples (recording partial rollouts), reference,
    // value queries, then every member's Q_MB at every rollout state.
    let mb_preds: Vec<MbPredictionSet> = stages.run(
        "model rollouts (pair x member)",
        pairs.len() * (n_mem + 1),
        || {
            pairs
                .par_iter()
                .map(|&(k, p)| {
                    let b = behaviors[k];
                    let key = key_of(&(
                        (&mbe_keys[k], n_mem, config.gamma, k_max),
                        (config.reference, config.fqe_val_episodes),
                        query_key(p)?,
                        &policy(p).policy,
                    ))?;
                    let computed = AtomicBool::new(false);
                    let set = store.get_or(&format!("mb-predictions-{b}-{p}"), &key, || {
                        computed.store(true, Ordering::Relaxed);
                        let (tuples, values) = query(p);
                        mb_prediction_set(
                            env,
                            &mbe[k],
                            &policy(p).policy,
                            QuerySets {
                                tuples: (&tuples.states, &tuples.actions),
                                reference: (&references[k].0, &references[k].1),
                                values: (&values.states, &values.actions),
                            },
                            (config.gamma, k_max),
                            (seed, &format!("mb/{name}/{b}/{p}")),
                            progress,
                        )
                    })?;
                    // A reused set counts as the whole pair's units at once.
                    if !computed.load(Ordering::Relaxed) {
                        (0..n_mem).for_each(|_| progress.advance());
                    }
                    progress.advance();
                    Ok(set)
                })
                .collect()
        },
    )?;

    // FQE predictions and every combination, per pair.
    let results: Vec<PairResult> =
        stages.run("estimates (SSW, SSWPR, ablations)", pairs.len(), || {
            pairs
                .par_iter()
                .enumerate()
                .map(|(pi, &(k, p))| {
                    let r = pair_result(
                        env,
                        &fqe[pi],
                        &mb_preds[pi],
                        query(p),
                        &references[k],
                        config,
                        (behaviors[k], p),
                    )?;
                    progress.advance();
                    Ok(r)
                })
                .collect()
        })?;

    Ok(EnvRun {
        env: env_id,
        config: config.clone(),
        seed,
        data: behaviors
            .iter()
            .zip(&data)
            .map(|(b, d)| (b.to_string(), d.summary().into()))
            .collect(),
        pairs: results,
        timings: stages.timings,
        reused: store.reused(),
        computed: store.computed(),
    })
}

/// FQE's predictions on every query set of a pair.
fn fqe_matrices(
    fqe: &FqeEnsemble,
    d: usize,
    (tuples, values): &(TupleSet, ValueSet),
    (ref_s, ref_a): &(Vec<Vec<Scalar>>, Vec<usize>),
    index: &RolloutIndex,
) -> Result<MethodMatrices> {
    Ok(MethodMatrices {
        tuples: fqe.predict(states_mat(&tuples.states, d).as_ref(), &tuples.actions)?,
        reference: fqe.predict(states_mat(ref_s, d).as_ref(), ref_a)?,
        values: fqe.predict(states_mat(&values.states, d).as_ref(), &values.actions)?,
        rollout: fqe.predict(states_mat(&index.states, d).as_ref(), &index.actions)?,
    })
}

/// Every estimate and ablation of one pair from its members' predictions.
fn pair_result(
    env: &dyn Environment,
    fqe: &[FqeEnsemble],
    mb_set: &MbPredictionSet,
    queries: &(TupleSet, ValueSet),
    reference: &(Vec<Vec<Scalar>>, Vec<usize>),
    config: &ExperimentConfig,
    (b, p): (&str, &str),
) -> Result<PairResult> {
    let (tuples, values) = queries;
    let truth = &tuples.truth;
    let index = RolloutIndex::new(&mb_set.paths);
    let mb = MethodMatrices {
        tuples: mat(&mb_set.tuples),
        reference: mat(&mb_set.reference),
        values: mat(&mb_set.values),
        rollout: mat(&mb_set.rollout),
    };
    let d = env.state_dim();
    let fqe_main = fqe_matrices(&fqe[0], d, queries, reference, &index)?;
    let paths = &mb_set.paths;
    let combine_at = |f: &MethodMatrices, c: Scalar, ks: &[usize]| -> Result<Combination> {
        combination(f, &mb, paths, &index, c, ks, config.gamma)
    };
    // Main: the configured c and k, and the k ablations from the same rollouts.
    let mut ks = vec![config.sswpr_k];
    ks.extend(&config.ablation_k);
    let main = combine_at(&fqe_main, config.c, &ks)?;
    let fqe_rows = rows(&fqe_main.tuples);
    let fqe_med = medians(&fqe_rows);
    let mb_med = medians(&mb_set.tuples);
    let avg = average(&fqe_med, &mb_med);
    let errors = |fqe: &[Scalar], ssw: &[Scalar], sswpr: &[Scalar]| PairErrors {
        fqe: mae(fqe, truth),
        mb: mae(&mb_med, truth),
        avg: mae(&average(fqe, &mb_med), truth),
        ssw: mae(ssw, truth),
        sswpr: mae(sswpr, truth),
    };
    let mut ablations = Vec::new();
    for &c in &config.ablation_c {
        let a = combine_at(&fqe_main, c, &[config.sswpr_k])?;
        ablations.push(Ablation {
            name: format!("c = {c}"),
            fqe: fqe_med.clone(),
            mae: errors(&fqe_med, &a.ssw, &a.sswpr[0]),
            ssw: a.ssw,
            sswpr: a.sswpr.into_iter().next().unwrap_or_default(),
        });
    }
    for (h, &k) in config.ablation_k.iter().enumerate() {
        let sswpr = main.sswpr[h + 1].clone();
        ablations.push(Ablation {
            name: format!("k = {k}"),
            fqe: fqe_med.clone(),
            mae: errors(&fqe_med, &main.ssw, &sswpr),
            ssw: main.ssw.clone(),
            sswpr,
        });
    }
    if let Some(norule) = fqe.get(1) {
        let f = fqe_matrices(norule, d, queries, reference, &index)?;
        let a = combine_at(&f, config.c, &[config.sswpr_k])?;
        let med = medians(&rows(&f.tuples));
        ablations.push(Ablation {
            name: "FQE rule none".to_string(),
            mae: errors(&med, &a.ssw, &a.sswpr[0]),
            fqe: med,
            ssw: a.ssw,
            sswpr: a.sswpr.into_iter().next().unwrap_or_default(),
        });
    }
    let (v_fqe, v_mb) = (medians(&rows(&fqe_main.values)), medians(&mb_set.values));
    let policy_values = PolicyValues {
        truth: values.value(&values.truth),
        fqe: values.value(&v_fqe),
        mb: values.value(&v_mb),
        avg: values.value(&average(&v_fqe, &v_mb)),
        ssw: values.value(&main.value_ssw),
    };
    let sswpr = main.sswpr[0].clone();
    Ok(PairResult {
        behavior: b.to_string(),
        policy: p.to_string(),
        states: tuples.states.clone(),
        actions: tuples.actions.clone(),
        truth: truth.clone(),
        mae: PairErrors {
            fqe: mae(&fqe_med, truth),
            mb: mae(&mb_med, truth),
            avg: mae(&avg, truth),
            ssw: mae(&main.ssw, truth),
            sswpr: mae(&sswpr, truth),
        },
        fqe: fqe_rows,
        mb: mb_set.tuples.clone(),
        ssw: main.ssw,
        sswpr,
        sswpr_weights: main.sswpr_weights[0].clone(),
        u_fqe: main.u_fqe,
        u_mb: main.u_mb,
        ablations,
        values: policy_values,
        fqe_stops: fqe[0]
            .members
            .iter()
            .map(|m| (m.reason, m.stopped_at))
            .collect(),
        mb_clamped_share: mb_set.clamped_share.clone(),
    })
}
