//! One environment's run of the evaluation protocol (docs/method.md §11), stage by stage:
//! logged data; model-based and FQE members (FQE also without its stopping rule, for the
//! ablation); evaluation tuples, policy-value queries and their ground truth; the
//! model-based members' rollouts (recording the first `k_max` steps for SSWPR, then every
//! member's `Q_MB` at every partial-rollout state); BVFT's two subsamples of each pair's
//! behavior data with the model-based members' values there ([`super::bvft`]); and per
//! pair FQE, MB, AVG, SSW, SSWPR and BVFT's pick with the `c`, `k` and stopping-rule
//! ablations ([`super::pair`]).
//!
//! Every finished artifact goes through the [`Store`]: data sets, each fitted member,
//! each evaluation policy's query sets and each pair's model-based predictions (on the
//! tuples and on BVFT's subsamples), keyed
//! by everything that produced them, so an interrupted run resumes and a changed
//! configuration never reuses a stale result. (FQE predictions and the combinations
//! are recomputed: they take well under a second.)

use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::Instant;

use super::ablation::AblationKind;
use super::artifacts::{Store, key_of};
use super::bvft::PairBvftSets;
use super::config::ExperimentConfig;
use super::pair::{PairInputs, PairResult, pair_result};
use super::queries::{TupleSet, ValueSet, tuple_set, value_set};
use super::results::EnvRun;
use crate::checked::Checked;
use crate::data::{Dataset, collect};
use crate::env::{EnvId, Environment};
use crate::estimate::{
    BvftQueries, MbPredictionSet, ModelPredictionRequest, QuerySets, mb_prediction_set,
    mb_prediction_sets,
};
use crate::nn::Precision;
use crate::ope::{
    FittedFqe, FittedFqeRules, FittedMbe, FqeConfig, FqeFitIn, FqeRule, KeepRule, MbeConfig,
    Perturbation, PreparedFqeData, RewardModel, StopRule, fqe_split, mbe_split,
};
use crate::parallel;
use crate::policy::fixtures::PolicyFixture;
use crate::policy::{Policy, QPolicy, Role};
use crate::predictions::Predictions;
use crate::progress::Progress;
use crate::scaling::FeatureScaler;
use crate::seed::Streams;
use crate::states::QuerySet;
use crate::{Result, Scalar};

mod model_fits;

/// The two behavior policies, whose data every estimator learns from (data sets are
/// indexed in this order).
const BEHAVIORS: [Role; 2] = Role::BEHAVIORS;

/// Queries per lockstep batch of the run's model rollouts (`RolloutRequest::chunk`): 0,
/// each request in one batch, as the recorded outputs were computed (a chunked request
/// can differ in its last bits).
const ONE_BATCH: usize = 0;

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
///
/// The estimators' networks train and predict in `config.precision`; data, policies,
/// ground truth and every combination stay in `f64`.
pub fn run_env(
    env_id: EnvId,
    config: &Checked<ExperimentConfig>,
    fixtures: &Path,
    out: Option<&Path>,
    seed: u64,
    progress: &dyn Progress,
) -> Result<EnvRun> {
    let run = EnvContext::new(env_id, config, fixtures, out, seed, progress)?;
    run_stages(&run)
}

/// The stages of [`run_env`].
fn run_stages(run: &EnvContext<'_>) -> Result<EnvRun> {
    let (config, progress, env_id, seed) = (run.config, run.progress, run.env_id, run.seed);
    let mut stages = Stages {
        progress,
        timings: Vec::new(),
    };
    let n_mem = config.members;
    let data = stages.run("logged data", 2, || run.logged_data())?;
    let (mbe_splits, fqe_splits) = run.splits(&data)?;
    let mbe = stages.run(
        "model-based fits (transition and reward models of each member)",
        2 * n_mem * (1 + run.reward_models.len()),
        || run.model_based_fits(&mbe_splits),
    )?;
    let fqe = stages.run(
        "FQE fits (members; each also without the stopping rule)",
        run.pairs.len() * n_mem,
        || run.fqe_fits(&fqe_splits),
    )?;
    let queries = stages.run("tuples and ground truth", Role::ALL.len(), || {
        run.query_sets()
    })?;
    let references = run.reference_sets(&fqe_splits);
    let mb_preds = stages.run(
        "model rollouts (reward model x pair x member)",
        run.reward_models.len() * run.pairs.len() * (n_mem + 1),
        || run.model_predictions(&mbe, &queries, &references),
    )?;
    let learned = config
        .ablation_learned_termination
        .then(|| -> Result<Vec<MbPredictionSet>> {
            let ensembles = stages.run(
                "termination models (learned-termination ablation, per member)",
                BEHAVIORS.len() * n_mem,
                || run.learned_termination_fits(&mbe_splits, &mbe[0]),
            )?;
            stages.run(
                "model rollouts (learned-termination ablation, pair x member)",
                run.pairs.len() * (n_mem + 1),
                || run.learned_termination_predictions(&ensembles, &queries, &references),
            )
        })
        .transpose()?;
    let bvft = (config.bvft_transitions > 0)
        .then(|| {
            let stage = "model rollouts for BVFT (pair x member, two subsamples)";
            stages.run(stage, run.pairs.len() * n_mem, || {
                run.bvft_sets(&data, &mbe[0])
            })
        })
        .transpose()?;
    let results = stages.run(
        "estimates (SSW, SSWPR, BVFT, ablations)",
        run.pairs.len(),
        || {
            let mb = (&mb_preds[..], learned.as_deref());
            let bvft = bvft.as_deref().map(|sets| (sets, &data[..]));
            run.pair_results(&fqe, mb, bvft, (&queries, &references))
        },
    )?;
    Ok(EnvRun {
        env: env_id,
        config: config.clone(),
        seed,
        data: BEHAVIORS
            .iter()
            .zip(&data)
            .map(|(&b, d)| (b, d.summary().into()))
            .collect(),
        pairs: results,
        timings: stages.timings,
        reused: run.store.reused(),
        computed: run.store.computed(),
    })
}

/// A data set's training and validation parts.
type Split = (Dataset, Dataset);

/// What every stage of one environment's run shares.
struct EnvContext<'a> {
    env_id: EnvId,
    env: &'static dyn Environment,
    name: &'static str,
    config: &'a ExperimentConfig,
    seed: u64,
    store: Store,
    /// The five policies, in [`Role::ALL`] order.
    policies: Vec<PolicyFixture>,
    /// `(behavior index, evaluation role)` of the eight pairs.
    pairs: Vec<(usize, Role)>,
    /// Keys of the two data sets (every later key builds on them).
    data_keys: Vec<String>,
    /// Keys of the two data sets' transition models (shared by every reward model).
    transition_keys: Vec<String>,
    /// The reward models fitted, the main one first.
    reward_models: Vec<RewardModel>,
    /// The checked model-based configuration of each reward model, in that order.
    mbe_configs: Vec<Checked<MbeConfig>>,
    /// The checked FQE configuration.
    fqe_config: Checked<FqeConfig>,
    progress: &'a dyn Progress,
}

impl<'a> EnvContext<'a> {
    fn new(
        env_id: EnvId,
        config: &'a ExperimentConfig,
        fixtures: &Path,
        out: Option<&Path>,
        seed: u64,
        progress: &'a dyn Progress,
    ) -> Result<Self> {
        let name = env_id.name();
        let policies: Vec<PolicyFixture> = Role::ALL
            .iter()
            .map(|&r| PolicyFixture::load_role(fixtures, env_id, r))
            .collect::<Result<_>>()?;
        // Each behavior's data evaluates its own policy too, then the three evaluation
        // policies.
        let pairs = (0..BEHAVIORS.len())
            .flat_map(|k| {
                let [e1, e2, e3] = Role::EVALUATIONS;
                [BEHAVIORS[k], e1, e2, e3].map(|p| (k, p))
            })
            .collect();
        let mut run = EnvContext {
            env_id,
            env: env_id.env(),
            name,
            config,
            seed,
            store: Store::new(out.map(|o| o.join(name)).as_deref()),
            policies,
            pairs,
            data_keys: Vec::new(),
            transition_keys: Vec::new(),
            reward_models: config.reward_models(),
            mbe_configs: Vec::new(),
            fqe_config: config.fqe.check()?,
            progress,
        };
        run.mbe_configs = run
            .reward_models
            .iter()
            .map(|&m| run.mbe_config(m).check())
            .collect::<Result<_>>()?;
        // Logged data, keyed by the behavior policy itself: retrained fixtures recollect.
        run.data_keys = BEHAVIORS
            .iter()
            .map(|b| {
                key_of(&(
                    format!("data/{name}/{b}"),
                    seed,
                    config.episodes,
                    run.policy(*b),
                ))
            })
            .collect::<Result<_>>()?;
        // The transition models do not depend on the reward model: their key holds the
        // configuration with the reward model fixed.
        let transition_config = run.mbe_config(RewardModel::TerminationAware);
        run.transition_keys = (0..BEHAVIORS.len())
            .map(|k| {
                run.tagged(key_of(&(
                    &run.data_keys[k],
                    &transition_config,
                    "mbe-transition",
                ))?)
            })
            .collect::<Result<_>>()?;
        Ok(run)
    }

    /// A member artifact's key with the ensembles' perturbation and precision in it
    /// (unchanged for the paper's perturbation in the default precision, so those
    /// artifacts keep their keys).
    fn tagged(&self, key: String) -> Result<String> {
        let key = match self.config.perturbation {
            Perturbation::Init => key,
            p => key_of(&(key, p))?,
        };
        match self.config.precision {
            p if p == Precision::default() => Ok(key),
            p => key_of(&(key, p)),
        }
    }

    /// The policy of `role`.
    fn policy(&self, role: Role) -> &QPolicy {
        &self.policies[role.index()].policy
    }

    /// Per data set, the model-based training / validation split (shared by every
    /// model-based fit), then FQE's split (fitting data for the members, and the source of
    /// SSW's reference sets).
    fn splits(&self, data: &[Dataset]) -> Result<(Vec<Split>, Vec<Split>)> {
        let config = self.config;
        let mbe = data
            .iter()
            .map(|d| mbe_split(d, config.mbe.val_fraction, self.seed))
            .collect::<Result<_>>()?;
        let fqe = data
            .iter()
            .map(|d| fqe_split(d, config.fqe_val_episodes))
            .collect::<Result<_>>()?;
        Ok((mbe, fqe))
    }

    fn scaler(&self) -> Result<FeatureScaler> {
        self.env.scaler()
    }

    /// The two behavior data sets (stored as their CSV text).
    fn logged_data(&self) -> Result<Vec<Dataset>> {
        let (env, name) = (self.env, self.name);
        BEHAVIORS
            .iter()
            .zip(&self.data_keys)
            .map(|(b, key)| {
                let csv: String = self.store.get_or(&format!("data-{b}"), key, || {
                    let label = format!("data/{name}/{b}");
                    let d = collect(
                        env,
                        self.policy(*b),
                        self.config.episodes,
                        self.seed,
                        &label,
                    )?;
                    Ok(d.to_csv())
                })?;
                self.progress.advance();
                Dataset::from_csv(&csv, &format!("data-{b}"), Some(env.n_actions()))
            })
            .collect()
    }

    /// The model-based configuration with reward model `model`.
    fn mbe_config(&self, model: RewardModel) -> MbeConfig {
        MbeConfig {
            reward_model: model,
            ..self.config.mbe.clone()
        }
    }

    /// The key of data set `k`'s reward models of kind `model`.
    fn reward_key(&self, k: usize, model: RewardModel) -> Result<String> {
        self.tagged(key_of(&(
            &self.data_keys[k],
            &self.mbe_config(model),
            "mbe-reward",
        ))?)
    }

    /// The rules FQE members are fitted with, with the names of their ablations: the
    /// configured one first (unnamed), then without the stopping rule (as configured)
    /// and, when the configured keep rule is another, keeping the lowest-TD network. One
    /// training run per member serves them all (the rules only choose when to stop and
    /// what to keep).
    fn fqe_rules(&self) -> Vec<(FqeRule, Option<AblationKind>)> {
        let fqe = &self.config.fqe;
        let main = FqeRule {
            stop: fqe.rule,
            keep: fqe.keep,
        };
        let mut rules = vec![(main, None)];
        if self.config.ablation_fqe_no_rule && fqe.rule != StopRule::None {
            let rule = FqeRule {
                stop: StopRule::None,
                ..main
            };
            rules.push((rule, Some(AblationKind::FqeNoRule)));
        }
        if fqe.keep != KeepRule::LowestTd {
            let rule = FqeRule {
                keep: KeepRule::LowestTd,
                ..main
            };
            rules.push((rule, Some(AblationKind::FqeKeepLowestTd)));
        }
        rules
    }

    /// Per pair, one FQE ensemble per rule ([`fqe_rules`](Self::fqe_rules)).
    fn fqe_fits(&self, splits: &[(Dataset, Dataset)]) -> Result<Vec<Vec<FittedFqe>>> {
        let rules: Vec<FqeRule> = self.fqe_rules().into_iter().map(|(r, _)| r).collect();
        let scaler = self.scaler()?;
        parallel::try_map(&self.pairs, |&(k, p)| {
            let key = self.fqe_key(k, p, &rules)?;
            self.fqe_pair(&splits[k], (k, p), &key, &rules, &scaler)
        })
    }

    fn fqe_key(&self, k: usize, p: Role, rules: &[FqeRule]) -> Result<String> {
        let cfg = FqeConfig {
            rule: StopRule::Paper,
            keep: KeepRule::LowestTd,
            ..self.config.fqe.clone()
        };
        // The stopping rules alone while every member keeps its lowest-TD network (the
        // keys from before the keep rule existed), else each rule whole.
        let stops: Vec<StopRule> = rules.iter().map(|r| r.stop).collect();
        let data = (&self.data_keys[k], self.config.fqe_val_episodes);
        let key = if rules.iter().all(|r| r.keep.is_lowest_td()) {
            key_of(&((data.0, data.1, &stops), &cfg, self.policy(p)))?
        } else {
            key_of(&((data.0, data.1, rules), &cfg, self.policy(p)))?
        };
        self.tagged(key)
    }

    /// One pair's FQE members, loaded or fitted, as one ensemble per rule.
    fn fqe_pair(
        &self,
        split: &(Dataset, Dataset),
        (k, p): (usize, Role),
        key: &str,
        rules: &[FqeRule],
        scaler: &FeatureScaler,
    ) -> Result<Vec<FittedFqe>> {
        let b = BEHAVIORS[k];
        let identity = format!("fqe/{}/{b}/{p}", self.name);
        let precision = self.config.precision;
        let prepare =
            |data: &Dataset| PreparedFqeData::new(precision, data, scaler, self.policy(p));
        // Fitting data (next-action probabilities under pi_e), built by the first member
        // that has to be fitted and shared by the rest.
        let fit_data: Mutex<Option<Arc<(PreparedFqeData, PreparedFqeData)>>> = Mutex::new(None);
        let get_data = || -> Result<Arc<(PreparedFqeData, PreparedFqeData)>> {
            let mut guard = fit_data.lock().unwrap_or_else(|e| e.into_inner());
            if let Some(d) = guard.as_ref() {
                return Ok(Arc::clone(d));
            }
            let d = Arc::new((prepare(&split.0)?, prepare(&split.1)?));
            *guard = Some(Arc::clone(&d));
            Ok(d)
        };
        let per_member: Vec<FittedFqeRules> = parallel::try_map_range(self.config.members, |m| {
            let member_key = key_of(&(key, m))?;
            let name = format!("fqe-{b}-{p}-m{m}");
            let fits = self.store.get_or_in(&name, &member_key, precision, || {
                let d = get_data()?;
                let resampled;
                let train = match self.config.perturbation {
                    Perturbation::Init => &d.0,
                    pert => {
                        resampled =
                            prepare(&pert.member_data(&split.0, (self.seed, &identity, m)))?;
                        &resampled
                    }
                };
                let fit = FqeFitIn {
                    train,
                    val: &d.1,
                    config: &self.fqe_config,
                    seed: self.seed,
                    identity: &identity,
                };
                fit.member_rules(rules, m)
            })?;
            self.progress.advance();
            Ok(fits)
        })?;
        (0..rules.len())
            .map(|r| {
                let members = per_member
                    .iter()
                    .map(|f| f.rule(r))
                    .collect::<Result<_>>()?;
                FittedFqe::from_members(scaler.clone(), members)
            })
            .collect()
    }

    fn query_key(&self, p: Role) -> Result<String> {
        let config = self.config;
        key_of(&(
            (self.name, p, self.seed),
            (config.tuple_episodes, config.tuples, config.truth_repeats),
            config.gamma,
            self.policy(p),
        ))
    }

    /// Evaluation tuples and policy-value queries with ground truth, per policy.
    fn query_sets(&self) -> Result<Vec<(TupleSet, ValueSet)>> {
        let (env, name, seed) = (self.env, self.name, self.seed);
        parallel::try_map(&Role::ALL, |&p| {
            let key = self.query_key(p)?;
            let pe = self.policy(p);
            let out = self.store.get_or(&format!("queries-{p}"), &key, || {
                let labels = (format!("tuples/{name}/{p}"), format!("truth/{name}/{p}"));
                let t = tuple_set(env, pe, self.config, seed, (&labels.0, &labels.1))?;
                let v = value_set(env, pe, self.config, seed, &format!("values/{name}/{p}"))?;
                Ok((t, v))
            })?;
            self.progress.advance();
            Ok(out)
        })
    }

    /// SSW's reference sets, from each behavior data's FQE training split.
    fn reference_sets(&self, fqe_splits: &[(Dataset, Dataset)]) -> Vec<QuerySet> {
        fqe_splits
            .iter()
            .enumerate()
            .map(|(k, (train, _))| {
                let label = format!("reference/{}/b{}", self.name, k + 1);
                train.draw(self.config.reference, self.seed, &label)
            })
            .collect()
    }

    /// Model-based predictions per reward model and pair: tuples (recording partial
    /// rollouts), reference, value queries, then every member's Q_MB at every rollout
    /// state. Indexed `[reward model][pair]`.
    fn model_predictions(
        &self,
        mbe: &[Vec<FittedMbe>],
        queries: &[(TupleSet, ValueSet)],
        references: &[QuerySet],
    ) -> Result<Vec<Vec<MbPredictionSet>>> {
        let per_pair: Vec<Vec<MbPredictionSet>> =
            parallel::try_map_range(self.pairs.len(), |pi| {
                self.pair_model_predictions(mbe, pi, queries, references)
            })?;
        let mut out: Vec<Vec<MbPredictionSet>> =
            self.reward_models.iter().map(|_| Vec::new()).collect();
        for sets in per_pair {
            for (v, set) in sets.into_iter().enumerate() {
                out[v].push(set);
            }
        }
        Ok(out)
    }

    /// Pair `pi`'s model-based prediction artifact of each reward model (in
    /// [`reward_models`](Self::reward_models) order), loaded where saved.
    fn pair_prediction_slots(
        &self,
        mbe: &[Vec<FittedMbe>],
        pi: usize,
    ) -> Result<Vec<PredictionSlot>> {
        let (config, n_mem) = (self.config, self.config.members);
        let (k, p) = self.pairs[pi];
        let b = BEHAVIORS[k];
        self.reward_models
            .iter()
            .enumerate()
            .map(|(v, &model)| {
                let name = format!("mb-predictions-{model}-{b}-{p}");
                let key = key_of(&(
                    (&self.transition_keys[k], self.reward_key(k, model)?),
                    (n_mem, config.gamma, config.k_max()),
                    (config.reference, config.fqe_val_episodes),
                    self.query_key(p)?,
                    self.policy(p),
                ))?;
                let like_main = v > 0 && mbe[v][k].predicts_like(&mbe[0][k]);
                let set = (!like_main).then(|| self.store.load(&name, &key)).flatten();
                // A reused set counts as the whole pair's units at once.
                if set.is_some() {
                    (0..n_mem).for_each(|_| self.progress.advance());
                }
                Ok(PredictionSlot {
                    name,
                    key,
                    like_main,
                    set,
                })
            })
            .collect()
    }

    /// Pair `pi`'s model-based predictions, one per reward model (in
    /// [`reward_models`](Self::reward_models) order). A reward model whose ensemble
    /// predicts exactly like the main one's shares its set; the others' missing sets are
    /// computed together, their members sharing each rollout (they share transition
    /// models, see [`mb_prediction_sets`]), and saved one artifact each.
    fn pair_model_predictions(
        &self,
        mbe: &[Vec<FittedMbe>],
        pi: usize,
        queries: &[(TupleSet, ValueSet)],
        references: &[QuerySet],
    ) -> Result<Vec<MbPredictionSet>> {
        let (k, p) = self.pairs[pi];
        let mut slots = self.pair_prediction_slots(mbe, pi)?;
        let missing: Vec<usize> = (0..slots.len())
            .filter(|&v| !slots[v].like_main && slots[v].set.is_none())
            .collect();
        if let Some((&first, rest)) = missing.split_first() {
            let (tuples, values) = &queries[p.index()];
            let label = format!("mb/{}/{}/{p}", self.name, BEHAVIORS[k]);
            let variants: Vec<&FittedMbe> = rest.iter().map(|&v| &mbe[v][k]).collect();
            let computed = mb_prediction_sets(
                &ModelPredictionRequest {
                    task: self.env,
                    ensemble: &mbe[first][k],
                    policy: self.policy(p) as &dyn Policy,
                    sets: QuerySets {
                        tuples: tuples.queries(),
                        reference: references[k].queries(),
                        values: values.queries(),
                    },
                    gamma: self.config.gamma,
                    k_max: self.config.k_max(),
                    streams: Streams::new(self.seed, &label),
                    progress: self.progress,
                    chunk: ONE_BATCH,
                    visit_every: 0,
                },
                &variants,
            )?;
            for (&v, set) in missing.iter().zip(computed) {
                let slot = &mut slots[v];
                slot.set = Some(self.store.save(&slot.name, &slot.key, set)?);
            }
        }
        let mut out: Vec<MbPredictionSet> = Vec::with_capacity(slots.len());
        for slot in slots {
            let set = if slot.like_main {
                (0..self.config.members).for_each(|_| self.progress.advance());
                // Only a later reward model is "like" the main one, so out[0] exists.
                out[0].clone()
            } else {
                // Invariant: every set not like the main one was loaded or computed above.
                slot.set
                    .expect("every reward model's set was loaded or computed")
            };
            self.progress.advance();
            out.push(set);
        }
        Ok(out)
    }

    /// Per pair, BVFT's two seeded subsamples of its behavior data (docs/method.md §16)
    /// and the main model-based members' values on their queries: plain rollouts, no
    /// partial rollouts recorded, saved one artifact per pair.
    fn bvft_sets(&self, data: &[Dataset], mbe: &[FittedMbe]) -> Result<Vec<PairBvftSets>> {
        let (config, n) = (self.config, self.config.bvft_transitions);
        let model = self.reward_models[0];
        parallel::try_map_range(self.pairs.len(), |pi| {
            let (k, p) = self.pairs[pi];
            let (b, pe) = (BEHAVIORS[k], self.policy(p));
            let label = format!("bvft/{}/{b}/{p}", self.name);
            let queries = [
                BvftQueries::new(&data[k], pe, n, (self.seed, &format!("{label}/first")))?,
                BvftQueries::new(&data[k], pe, n, (self.seed, &format!("{label}/second")))?,
            ];
            let key = key_of(&(
                (&self.transition_keys[k], self.reward_key(k, model)?),
                (config.members, config.gamma, n),
                pe,
            ))?;
            let name = format!("mb-bvft-{model}-{b}-{p}");
            let loaded = self.store.load(&name, &key);
            let mb: [Predictions; 2] = match loaded {
                Some(mb) => {
                    (0..config.members).for_each(|_| self.progress.advance());
                    mb
                }
                None => {
                    let none = QuerySet::new(self.env.state_dim());
                    // The two subsamples ride in the tuple and reference slots of one
                    // request (their rollouts draw from distinct streams).
                    let set = mb_prediction_set(&ModelPredictionRequest {
                        task: self.env,
                        ensemble: &mbe[k],
                        policy: pe as &dyn Policy,
                        sets: QuerySets {
                            tuples: queries[0].queries().queries(),
                            reference: queries[1].queries().queries(),
                            values: none.queries(),
                        },
                        gamma: config.gamma,
                        k_max: 0,
                        streams: Streams::new(self.seed, &format!("mb-{label}")),
                        progress: self.progress,
                        chunk: ONE_BATCH,
                        visit_every: 0,
                    })?;
                    self.store.save(&name, &key, [set.tuples, set.reference])?
                }
            };
            Ok(PairBvftSets { queries, mb })
        })
    }

    /// FQE predictions and every combination, per pair.
    fn pair_results(
        &self,
        fqe: &[Vec<FittedFqe>],
        (mb_preds, learned): (&[Vec<MbPredictionSet>], Option<&[MbPredictionSet]>),
        bvft: Option<(&[PairBvftSets], &[Dataset])>,
        (queries, references): (&[(TupleSet, ValueSet)], &[QuerySet]),
    ) -> Result<Vec<PairResult>> {
        let indexed: Vec<(usize, (usize, Role))> = self.pairs.iter().copied().enumerate().collect();
        let kinds: Vec<Option<AblationKind>> =
            self.fqe_rules().into_iter().map(|(_, n)| n).collect();
        parallel::try_map(&indexed, |&(pi, (k, p))| {
            let (tuples, values) = &queries[p.index()];
            let fqe_ablations: Vec<(AblationKind, &FittedFqe)> = kinds
                .iter()
                .zip(&fqe[pi])
                .filter_map(|(n, e)| n.map(|n| (n, e)))
                .collect();
            let mb: Vec<(RewardModel, &MbPredictionSet)> = self
                .reward_models
                .iter()
                .zip(mb_preds)
                .map(|(&model, sets)| (model, &sets[pi]))
                .collect();
            let r = pair_result(&PairInputs {
                task: self.env,
                fqe: &fqe[pi][0],
                fqe_ablations: &fqe_ablations,
                mb: &mb,
                mb_learned_termination: learned.map(|l| &l[pi]),
                tuples,
                values,
                reference: &references[k],
                bvft: bvft.map(|(sets, data)| (&sets[pi], &data[k])),
                config: self.config,
                roles: (BEHAVIORS[k], p),
            })?;
            self.progress.advance();
            Ok(r)
        })
    }
}

/// One reward model's prediction artifact of a pair: where it is saved and, once loaded
/// or computed, the set (none while missing, and none for a model whose ensemble
/// predicts exactly like the main one's: it takes the main set).
struct PredictionSlot {
    name: String,
    key: String,
    like_main: bool,
    set: Option<MbPredictionSet>,
}
