//! The model-based members' fits of one environment's run (stages of [`EnvContext`]'s):
//! each member's transition model and its reward models, fitted once and shared by every
//! reward model's ensemble; and the "MB termination learned" ablation (docs/method.md
//! §7a), each member's rollouts ended by a termination classifier learned from its own
//! training data in place of the environment's known rule, with that ensemble's
//! predictions for every pair.

use super::{BEHAVIORS, EnvContext, ONE_BATCH};
use crate::checked::Checked;
use crate::data::Dataset;
use crate::env::Environment;
use crate::estimate::{MbPredictionSet, ModelPredictionRequest, QuerySets, mb_prediction_set};
use crate::experiment::artifacts::key_of;
use crate::experiment::queries::{TupleSet, ValueSet};
use crate::ope::{
    FittedMbe, FittedMbeMember, FittedReward, FittedTermination, FittedTransition, MbeConfig,
    MemberFit, ModelStreams, member_identity,
};
use crate::parallel;
use crate::policy::Policy;
use crate::seed::{Streams, stream};
use crate::states::QuerySet;
use crate::{Error, Result};

impl EnvContext<'_> {
    /// Per reward model (in [`reward_models`](Self::reward_models) order), the
    /// model-based ensemble of each data set: transition models fitted once per member and
    /// shared, one reward model per member and kind.
    pub(super) fn model_based_fits(
        &self,
        splits: &[(Dataset, Dataset)],
    ) -> Result<Vec<Vec<FittedMbe>>> {
        let n_mem = self.config.members;
        let per_set = BEHAVIORS.len() * n_mem;
        // Unit u < per_set: transition of (k, m); after: reward model (u - per_set) / per_set.
        let units = per_set * (1 + self.reward_models.len());
        let mut parts: Vec<MemberPart> = parallel::try_map_range(units, |u| {
            let (v, t) = (u / per_set, u % per_set);
            let (k, m) = (t / n_mem, t % n_mem);
            let part = self.member_part(&splits[k], (k, m), v.checked_sub(1))?;
            self.progress.advance();
            Ok(part)
        })?;
        let rewards = parts.split_off(per_set);
        let transitions = parts;
        (0..self.reward_models.len())
            .map(|v| {
                (0..BEHAVIORS.len())
                    .map(|k| {
                        let members = (0..n_mem)
                            .map(|m| {
                                let t = k * n_mem + m;
                                let (tr, r) = (&transitions[t], &rewards[v * per_set + t]);
                                MemberPart::member(tr, r, &splits[k].0, self.env)
                            })
                            .collect::<Result<Vec<_>>>()?;
                        FittedMbe::from_members(members)
                    })
                    .collect()
            })
            .collect()
    }

    /// `f` of member `m` of data set `k`'s fit under `config`: its training data
    /// (perturbed as configured), the split's validation data, its streams and identity.
    fn with_member_fit<R>(
        &self,
        split: &(Dataset, Dataset),
        (k, m): (usize, usize),
        config: &Checked<MbeConfig>,
        f: impl FnOnce(&MemberFit<'_>) -> Result<R>,
    ) -> Result<R> {
        let ensemble = format!("mbe/{}/{}", self.name, BEHAVIORS[k]);
        let identity = member_identity(&ensemble, m);
        let train = self
            .config
            .perturbation
            .member_data(&split.0, (self.seed, &ensemble, m));
        f(&MemberFit {
            train: train.as_ref(),
            val: &split.1,
            task: self.env,
            config,
            streams: ModelStreams::draw(&mut stream(self.seed, &identity)),
            name: &identity,
        })
    }

    /// Member `m` of data set `k`: its transition model (`variant` `None`) or its reward
    /// model of kind `reward_models[variant]`, loaded or fitted.
    fn member_part(
        &self,
        split: &(Dataset, Dataset),
        (k, m): (usize, usize),
        variant: Option<usize>,
    ) -> Result<MemberPart> {
        let b = BEHAVIORS[k];
        let precision = self.config.precision;
        let config = &self.mbe_configs[variant.unwrap_or(0)];
        self.with_member_fit(split, (k, m), config, |fit| match variant {
            None => {
                let key = key_of(&(&self.transition_keys[k], m))?;
                let name = format!("mbe-transition-{b}-m{m}");
                let t = self.store.get_or_in(&name, &key, precision, || {
                    FittedTransition::fit(precision, fit)
                })?;
                Ok(MemberPart::Transition(t))
            }
            Some(v) => {
                let model = self.reward_models[v];
                let key = key_of(&(self.reward_key(k, model)?, m))?;
                let name = format!("mbe-reward-{model}-{b}-m{m}");
                let r = self.store.get_or_in(&name, &key, precision, || {
                    FittedReward::fit(precision, fit, model)
                })?;
                Ok(MemberPart::Reward(r))
            }
        })
    }

    /// Per data set, the main reward model's ensemble with each member's rollouts ended
    /// by a termination classifier learned from its own training data (docs/method.md
    /// §7a) instead of the environment's known rule; the transition and reward models are
    /// the main run's.
    pub(super) fn learned_termination_fits(
        &self,
        splits: &[(Dataset, Dataset)],
        main: &[FittedMbe],
    ) -> Result<Vec<FittedMbe>> {
        let n_mem = self.config.members;
        let mains: Vec<Vec<FittedMbeMember>> = main.iter().map(FittedMbe::members).collect();
        let mut learned = parallel::try_map_range(BEHAVIORS.len() * n_mem, |t| {
            let (k, m) = (t / n_mem, t % n_mem);
            let member = mains[k].get(m).cloned().ok_or_else(|| {
                Error::input("learned termination", format!("no main member {m}"))
            })?;
            let with = self.learned_member(&splits[k], (k, m), member)?;
            self.progress.advance();
            Ok(with)
        })?
        .into_iter();
        (0..BEHAVIORS.len())
            .map(|_| FittedMbe::from_members(learned.by_ref().take(n_mem).collect()))
            .collect()
    }

    /// Member `m` of data set `k` with its termination classifier (loaded, or fitted from
    /// the member's own training data and stream) in place of the known rule.
    fn learned_member(
        &self,
        split: &(Dataset, Dataset),
        (k, m): (usize, usize),
        member: FittedMbeMember,
    ) -> Result<FittedMbeMember> {
        let b = BEHAVIORS[k];
        let precision = self.config.precision;
        let key = key_of(&(&self.transition_keys[k], m, "mbe-termination"))?;
        self.with_member_fit(split, (k, m), &self.mbe_configs[0], |fit| {
            let termination = self.store.get_or_in(
                &format!("mbe-termination-{b}-m{m}"),
                &key,
                precision,
                || FittedTermination::fit(precision, fit),
            )?;
            member.with_learned_termination(termination, fit.train, self.env)
        })
    }

    /// Per pair, the learned-termination ensemble's predictions (as
    /// [`pair_model_predictions`](Self::pair_model_predictions) gives the main one's),
    /// loaded where saved.
    pub(super) fn learned_termination_predictions(
        &self,
        ensembles: &[FittedMbe],
        queries: &[(TupleSet, ValueSet)],
        references: &[QuerySet],
    ) -> Result<Vec<MbPredictionSet>> {
        let (config, n_mem) = (self.config, self.config.members);
        parallel::try_map_range(self.pairs.len(), |pi| {
            let (k, p) = self.pairs[pi];
            let b = BEHAVIORS[k];
            let model = config.mbe.reward_model;
            let key = key_of(&(
                (&self.transition_keys[k], self.reward_key(k, model)?),
                ("learned termination", n_mem, config.gamma, config.k_max()),
                (config.reference, config.fqe_val_episodes),
                self.query_key(p)?,
                self.policy(p),
            ))?;
            let name = format!("mb-predictions-learned-termination-{b}-{p}");
            let set = self.store.get_or(&name, &key, || {
                let (tuples, values) = &queries[p.index()];
                let label = format!("mb/{}/{b}/{p}", self.name);
                mb_prediction_set(&ModelPredictionRequest {
                    task: self.env,
                    ensemble: &ensembles[k],
                    policy: self.policy(p) as &dyn Policy,
                    sets: QuerySets {
                        tuples: tuples.queries(),
                        reference: references[k].queries(),
                        values: values.queries(),
                    },
                    gamma: config.gamma,
                    k_max: config.k_max(),
                    streams: Streams::new(self.seed, &label),
                    progress: self.progress,
                    chunk: ONE_BATCH,
                    visit_every: 0,
                })
            })?;
            self.progress.advance();
            Ok(set)
        })
    }
}

/// One fitted part of a model-based member.
enum MemberPart {
    Transition(FittedTransition),
    Reward(FittedReward),
}

impl MemberPart {
    /// The member made of a transition part and a reward part.
    fn member(
        transition: &MemberPart,
        reward: &MemberPart,
        train: &Dataset,
        task: &dyn Environment,
    ) -> Result<FittedMbeMember> {
        match (transition, reward) {
            (MemberPart::Transition(t), MemberPart::Reward(r)) => {
                FittedMbeMember::new(t.clone(), r.clone(), train, task)
            }
            _ => Err(Error::input("model-based fits", "parts out of order")),
        }
    }
}
