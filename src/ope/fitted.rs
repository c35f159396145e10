//! The estimators without their precision: prepared data, fitted members and ensembles in
//! whichever precision a run chose ([`Precision`]), as [`InPrecision`] values that fit,
//! predict and roll out in their own precision and answer in `f64`.
//!
//! This is where precision stops: `estimate`, the paper's run and a user's evaluation hold
//! these types and never a `T: Float`. Each method matches on the variant once and calls
//! the generic code of [`super::fqe`], [`super::mbe`] and [`super::ensemble`], so an `f64`
//! value computes exactly what the generic `f64` type does. Values that must work
//! together (an FQE fit's two data sets, an ensemble's members, ensembles rolled out
//! together) must share a precision; otherwise the call is an [`Error::InvalidInput`].

use super::ensemble::{FqeEnsemble, FqeFit, MbeEnsemble, MbeFit, MbePredictions};
use super::fqe::FqeRule;
use super::fqe::{FqeConfig, FqeData, FqeMember, StepInput};
use super::mbe::{
    LearnedTermination, MbeMember, MemberFit, ModelRollouts, RewardModel, RewardNets, RolloutEnds,
    RolloutRequest, Termination, TerminationRecord, TransitionModel, fit_member_reward,
    fit_member_termination, fit_member_transition, shared_rollouts,
};
use super::stopping::StopReason;
use crate::checked::Checked;
use crate::data::{ActionColumn, Dataset};
use crate::env::{ActionBox, ActionSpace, Task};
use crate::nn::{
    Family, Float, InPrecision, Precision, PrecisionTag, each_precision, map_precision,
};
use crate::policy::Policy;
use crate::predictions::Predictions;
use crate::scaling::FeatureScaler;
use crate::states::{Queries, QueryColumn, States};
use crate::{Error, Result, Scalar};

macro_rules! family {
    ($(#[$doc:meta])* $family:ident => $of:ty) => {
        $(#[$doc])*
        #[derive(Clone, Copy, Debug)]
        pub struct $family;
        impl Family for $family {
            type Of<T: Float> = $of;
        }
    };
}

family!(
    /// [`FqeData`] in some precision.
    FqeDataFamily => FqeData<T>
);
family!(
    /// An [`FqeMember`] in some precision.
    FqeMemberFamily => FqeMember<T>
);
family!(
    /// One [`FqeMember`] per stopping rule, in some precision.
    FqeRulesFamily => Vec<FqeMember<T>>
);
family!(
    /// An [`FqeEnsemble`] in some precision.
    FqeEnsembleFamily => FqeEnsemble<T>
);
family!(
    /// A [`TransitionModel`] in some precision.
    TransitionFamily => TransitionModel<T>
);
family!(
    /// [`RewardNets`] in some precision.
    RewardFamily => RewardNets<T>
);
family!(
    /// A [`LearnedTermination`] in some precision.
    TerminationFamily => LearnedTermination<T>
);
family!(
    /// An [`MbeMember`] in some precision.
    MbeMemberFamily => MbeMember<T>
);
family!(
    /// An [`MbeEnsemble`] in some precision.
    MbeEnsembleFamily => MbeEnsemble<T>
);

/// Transitions prepared for FQE ([`FqeData`]) for networks in some precision.
pub type PreparedFqeData = InPrecision<FqeDataFamily>;
/// A fitted FQE member in some precision.
pub type FittedFqeMember = InPrecision<FqeMemberFamily>;
/// One FQE member fitted once per stopping rule along one training run, in some precision.
pub type FittedFqeRules = InPrecision<FqeRulesFamily>;
/// A fitted FQE ensemble in some precision.
pub type FittedFqe = InPrecision<FqeEnsembleFamily>;
/// A member's fitted transition model in some precision.
pub type FittedTransition = InPrecision<TransitionFamily>;
/// A member's fitted reward model in some precision.
pub type FittedReward = InPrecision<RewardFamily>;
/// A member's learned termination rule in some precision.
pub type FittedTermination = InPrecision<TerminationFamily>;
/// A fitted model-based member in some precision.
pub type FittedMbeMember = InPrecision<MbeMemberFamily>;
/// A fitted model-based ensemble in some precision.
pub type FittedMbe = InPrecision<MbeEnsembleFamily>;

/// The error of values that must share a precision and do not.
fn mismatch(what: &str, expected: Precision, found: Precision) -> Error {
    Error::input(
        what,
        format!("everything must be in one precision: expected {expected}, found {found}"),
    )
}

/// The `T` instances of `values`, which must all be in `T`'s precision.
fn all_in<'a, T: PrecisionTag, F: Family>(
    what: &str,
    values: &[&'a InPrecision<F>],
) -> Result<Vec<&'a F::Of<T>>> {
    values
        .iter()
        .map(|v| T::select(v).ok_or_else(|| mismatch(what, T::PRECISION, v.precision())))
        .collect()
}

/// The `T` instances of owned `values`, which must all be in `T`'s precision.
fn all_owned_in<T: PrecisionTag, F: Family>(
    what: &str,
    values: Vec<InPrecision<F>>,
) -> Result<Vec<F::Of<T>>> {
    values
        .into_iter()
        .map(|v| {
            let found = v.precision();
            T::take(v).ok_or_else(|| mismatch(what, T::PRECISION, found))
        })
        .collect()
}

impl PreparedFqeData {
    /// [`FqeData::new_in`] in `precision`.
    ///
    /// # Errors
    /// As [`FqeData::new_in`].
    pub fn new(
        precision: Precision,
        data: &Dataset,
        scaler: &FeatureScaler,
        policy: &dyn Policy,
    ) -> Result<Self> {
        Ok(match precision {
            Precision::F64 => InPrecision::F64(FqeData::new_in(data, scaler, policy)?),
            Precision::F32 => InPrecision::F32(FqeData::new_in(data, scaler, policy)?),
        })
    }

    /// [`FqeData::continuous_in`] in `precision`.
    ///
    /// # Errors
    /// As [`FqeData::continuous_in`].
    pub fn continuous(
        precision: Precision,
        data: &crate::data::ContinuousDataset,
        scaler: &FeatureScaler,
        (bounds, next_actions, samples): (&ActionBox, &States, usize),
    ) -> Result<Self> {
        Ok(match precision {
            Precision::F64 => InPrecision::F64(FqeData::continuous_in(
                data,
                scaler,
                bounds,
                next_actions,
                samples,
            )?),
            Precision::F32 => InPrecision::F32(FqeData::continuous_in(
                data,
                scaler,
                bounds,
                next_actions,
                samples,
            )?),
        })
    }

    /// [`FqeData::end_bootstrap_at`] in whichever precision the data is.
    ///
    /// # Errors
    /// As [`FqeData::end_bootstrap_at`].
    pub fn end_bootstrap_at(&mut self, ended: &[bool]) -> Result<()> {
        match self {
            InPrecision::F64(d) => d.end_bootstrap_at(ended),
            InPrecision::F32(d) => d.end_bootstrap_at(ended),
        }
    }

    /// [`FqeData::with_steps`] in whichever precision the data is.
    ///
    /// # Errors
    /// As [`FqeData::with_steps`].
    pub fn with_steps(&mut self, steps: &[usize], input: StepInput) -> Result<()> {
        match self {
            InPrecision::F64(d) => d.with_steps(steps, input),
            InPrecision::F32(d) => d.with_steps(steps, input),
        }
    }

    /// [`FqeData::with_next_probabilities_in`] in `precision`.
    ///
    /// # Errors
    /// As [`FqeData::with_next_probabilities_in`].
    pub fn with_next_probabilities(
        precision: Precision,
        data: &Dataset,
        scaler: &FeatureScaler,
        (n_actions, next_probs): (usize, Vec<Scalar>),
    ) -> Result<Self> {
        Ok(match precision {
            Precision::F64 => InPrecision::F64(FqeData::with_next_probabilities_in(
                data, scaler, n_actions, next_probs,
            )?),
            Precision::F32 => InPrecision::F32(FqeData::with_next_probabilities_in(
                data, scaler, n_actions, next_probs,
            )?),
        })
    }
}

/// [`FqeFit`] with its data in a precision chosen at run time: what every member of one
/// FQE fit shares.
#[derive(Clone, Copy, Debug)]
pub struct FqeFitIn<'a> {
    /// Training transitions.
    pub train: &'a PreparedFqeData,
    /// Validation transitions (in the same precision).
    pub val: &'a PreparedFqeData,
    /// The checked configuration.
    pub config: &'a Checked<FqeConfig>,
    /// The master seed.
    pub seed: u64,
    /// The ensemble's identity.
    pub identity: &'a str,
}

impl FqeFitIn<'_> {
    /// The fit in `T`, if both data sets are in `T`'s precision.
    fn typed<T: PrecisionTag>(&self) -> Result<FqeFit<'_, T>> {
        let data = all_in::<T, _>("FQE fit data", &[self.train, self.val])?;
        Ok(FqeFit {
            train: data[0],
            val: data[1],
            config: self.config,
            seed: self.seed,
            identity: self.identity,
        })
    }

    /// [`FqeEnsemble::fit_member`] in the data's precision.
    ///
    /// # Errors
    /// If the two data sets differ in precision, or as [`FqeEnsemble::fit_member`].
    pub fn member(&self, k: usize) -> Result<FittedFqeMember> {
        Ok(match self.train.precision() {
            Precision::F64 => InPrecision::F64(FqeEnsemble::fit_member(&self.typed()?, k)?),
            Precision::F32 => InPrecision::F32(FqeEnsemble::fit_member(&self.typed()?, k)?),
        })
    }

    /// [`FqeEnsemble::fit_member_rules`] in the data's precision.
    ///
    /// # Errors
    /// If the two data sets differ in precision, or as [`FqeEnsemble::fit_member_rules`].
    pub fn member_rules(&self, rules: &[FqeRule], k: usize) -> Result<FittedFqeRules> {
        Ok(match self.train.precision() {
            Precision::F64 => {
                InPrecision::F64(FqeEnsemble::fit_member_rules(&self.typed()?, rules, k)?)
            }
            Precision::F32 => {
                InPrecision::F32(FqeEnsemble::fit_member_rules(&self.typed()?, rules, k)?)
            }
        })
    }
}

impl FittedFqeRules {
    /// The member kept under rule `r` (in the order the rules were given).
    ///
    /// # Errors
    /// If there is no rule `r`.
    pub fn rule(&self, r: usize) -> Result<FittedFqeMember> {
        let missing = || Error::input("FQE rules", format!("no member for rule {r}"));
        Ok(map_precision!(self, v => v.get(r).ok_or_else(missing)?.clone()))
    }
}

impl FittedFqeMember {
    /// Why and when the member stopped.
    pub fn stop(&self) -> (StopReason, usize) {
        each_precision!(self, m => (m.reason, m.stopped_at))
    }
}

impl FittedFqe {
    /// [`FqeEnsemble::from_members`] of members in one precision.
    ///
    /// # Errors
    /// If there are fewer than two members or they differ in precision.
    pub fn from_members(scaler: FeatureScaler, members: Vec<FittedFqeMember>) -> Result<Self> {
        let Some(first) = members.first() else {
            return Err(Error::config(
                "members",
                "an ensemble needs at least 2 members",
            ));
        };
        Ok(match first.precision() {
            Precision::F64 => InPrecision::F64(FqeEnsemble::from_members(
                scaler,
                all_owned_in("FQE members", members)?,
            )?),
            Precision::F32 => InPrecision::F32(FqeEnsemble::from_members(
                scaler,
                all_owned_in("FQE members", members)?,
            )?),
        })
    }

    /// Number of members.
    pub fn len(&self) -> usize {
        each_precision!(self, e => e.members.len())
    }

    /// Whether the ensemble has no members (never, once built).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// [`FqeEnsemble::predict`]: every member's `Q(s_i, a_i)`, in `f64`.
    ///
    /// # Errors
    /// As [`FqeEnsemble::predict`].
    pub fn predict(&self, queries: Queries<'_>) -> Result<Predictions> {
        each_precision!(self, e => e.predict(queries))
    }

    /// [`FqeEnsemble::predict_in`], in `f64`.
    ///
    /// # Errors
    /// As [`FqeEnsemble::predict_in`].
    pub fn predict_in<C: QueryColumn>(
        &self,
        queries: Queries<'_, C>,
        space: &ActionSpace,
    ) -> Result<Predictions> {
        each_precision!(self, e => e.predict_in(queries, space))
    }

    /// [`FqeEnsemble::predict_in_at`], in `f64`.
    ///
    /// # Errors
    /// As [`FqeEnsemble::predict_in_at`].
    pub fn predict_in_at<C: QueryColumn>(
        &self,
        queries: Queries<'_, C>,
        space: &ActionSpace,
        at: Option<&[usize]>,
    ) -> Result<Predictions> {
        each_precision!(self, e => e.predict_in_at(queries, space, at))
    }

    /// Per member: why and when it stopped.
    pub fn stops(&self) -> Vec<(StopReason, usize)> {
        each_precision!(self, e => e.members.iter().map(|m| (m.reason, m.stopped_at)).collect())
    }
}

impl FittedTransition {
    /// [`fit_member_transition`] in `precision`.
    ///
    /// # Errors
    /// As [`fit_member_transition`].
    pub fn fit<A: ActionColumn>(precision: Precision, fit: &MemberFit<'_, A>) -> Result<Self> {
        Ok(match precision {
            Precision::F64 => InPrecision::F64(fit_member_transition(fit)?),
            Precision::F32 => InPrecision::F32(fit_member_transition(fit)?),
        })
    }
}

impl FittedReward {
    /// [`fit_member_reward`] of `model` in `precision`.
    ///
    /// # Errors
    /// As [`fit_member_reward`].
    pub fn fit<A: ActionColumn>(
        precision: Precision,
        fit: &MemberFit<'_, A>,
        model: RewardModel,
    ) -> Result<Self> {
        Ok(match precision {
            Precision::F64 => InPrecision::F64(fit_member_reward(fit, model)?),
            Precision::F32 => InPrecision::F32(fit_member_reward(fit, model)?),
        })
    }
}

impl FittedTermination {
    /// [`fit_member_termination`] in `precision`.
    ///
    /// # Errors
    /// As [`fit_member_termination`].
    pub fn fit<A: ActionColumn>(precision: Precision, fit: &MemberFit<'_, A>) -> Result<Self> {
        Ok(match precision {
            Precision::F64 => InPrecision::F64(fit_member_termination(fit)?),
            Precision::F32 => InPrecision::F32(fit_member_termination(fit)?),
        })
    }
}

/// One of a model-based member's networks, fitted on its own (each from its own stream of
/// [`crate::ope::ModelStreams`], so a member's networks can be fitted in parallel and
/// give bit for bit the member fitted in one go).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MemberNet {
    /// The transition model.
    Transition,
    /// A reward model.
    Reward(RewardModel),
    /// The termination classifier of a learned rule.
    Termination,
}

impl MemberNet {
    /// The networks a member with reward model `reward` and termination rule `rule` has,
    /// in the order [`FittedMbeMember::from_nets`] takes them.
    pub fn of(reward: RewardModel, rule: Termination) -> Vec<MemberNet> {
        let mut nets = vec![MemberNet::Transition, MemberNet::Reward(reward)];
        if rule == Termination::Learned {
            nets.push(MemberNet::Termination);
        }
        nets
    }
}

/// A fitted [`MemberNet`], in some precision.
#[derive(Clone, Debug, PartialEq)]
pub enum FittedNet {
    /// The transition model.
    Transition(FittedTransition),
    /// A reward model.
    Reward(FittedReward),
    /// A learned termination rule.
    Termination(FittedTermination),
}

impl FittedNet {
    /// Fits `net` of the member `fit` in `precision`.
    ///
    /// # Errors
    /// As the net's own fit.
    pub fn fit<A: ActionColumn>(
        net: MemberNet,
        precision: Precision,
        fit: &MemberFit<'_, A>,
    ) -> Result<Self> {
        Ok(match net {
            MemberNet::Transition => FittedNet::Transition(FittedTransition::fit(precision, fit)?),
            MemberNet::Reward(model) => {
                FittedNet::Reward(FittedReward::fit(precision, fit, model)?)
            }
            MemberNet::Termination => {
                FittedNet::Termination(FittedTermination::fit(precision, fit)?)
            }
        })
    }
}

impl FittedMbeMember {
    /// The member made of its networks fitted one by one ([`MemberNet::of`] its reward
    /// model and `rule`, in that order), ending its rollouts by `rule`: bit for bit the
    /// member [`crate::ope::mbe::fit`] fits in one go on the same data and streams.
    ///
    /// # Errors
    /// If the networks are not those of [`MemberNet::of`] or differ in precision.
    pub fn from_nets<A: ActionColumn>(
        nets: Vec<FittedNet>,
        rule: Termination,
        train: &Dataset<A>,
        task: &dyn Task,
    ) -> Result<Self> {
        let mut nets = nets.into_iter();
        let (Some(FittedNet::Transition(t)), Some(FittedNet::Reward(r))) =
            (nets.next(), nets.next())
        else {
            return Err(Error::input(
                "model-based member",
                "its networks must be a transition model, then a reward model",
            ));
        };
        let member = FittedMbeMember::new(t, r, train, task)?;
        match (rule, nets.next()) {
            (Termination::Declared, None) => Ok(member),
            (Termination::Learned, Some(FittedNet::Termination(c))) => {
                member.with_learned_termination(c, train, task)
            }
            (Termination::None, None) => {
                Ok(map_precision!(member, m => m.with_ends(RolloutEnds::Horizon, train, task)))
            }
            _ => Err(Error::input(
                "model-based member",
                format!("its networks do not match its termination rule {rule}"),
            )),
        }
    }

    /// [`MbeMember::with_ends`] with the learned rule `termination`: the member's
    /// rollouts end by it instead of the task's declared rule.
    ///
    /// # Errors
    /// If the member and the rule differ in precision.
    pub fn with_learned_termination<A: ActionColumn>(
        self,
        termination: FittedTermination,
        train: &Dataset<A>,
        task: &dyn Task,
    ) -> Result<Self> {
        match (self, termination) {
            (InPrecision::F64(m), InPrecision::F64(t)) => Ok(InPrecision::F64(m.with_ends(
                RolloutEnds::Learned(t),
                train,
                task,
            ))),
            (InPrecision::F32(m), InPrecision::F32(t)) => Ok(InPrecision::F32(m.with_ends(
                RolloutEnds::Learned(t),
                train,
                task,
            ))),
            (m, t) => Err(mismatch(
                "learned termination",
                m.precision(),
                t.precision(),
            )),
        }
    }

    /// [`MbeMember::new`] from models in one precision.
    ///
    /// # Errors
    /// If the two models differ in precision.
    pub fn new<A: ActionColumn>(
        transition: FittedTransition,
        reward: FittedReward,
        train: &Dataset<A>,
        task: &dyn Task,
    ) -> Result<Self> {
        match (transition, reward) {
            (InPrecision::F64(t), InPrecision::F64(r)) => {
                Ok(InPrecision::F64(MbeMember::new(t, r, train, task)))
            }
            (InPrecision::F32(t), InPrecision::F32(r)) => {
                Ok(InPrecision::F32(MbeMember::new(t, r, train, task)))
            }
            (t, r) => Err(mismatch("model-based member", t.precision(), r.precision())),
        }
    }

    /// [`MbeEnsemble::fit_member_in`] in `precision`.
    ///
    /// # Errors
    /// As [`MbeEnsemble::fit_member_in`].
    pub fn fit(precision: Precision, fit: &MbeFit<'_>, k: usize) -> Result<Self> {
        Ok(match precision {
            Precision::F64 => InPrecision::F64(MbeEnsemble::fit_member_in(fit, k)?),
            Precision::F32 => InPrecision::F32(MbeEnsemble::fit_member_in(fit, k)?),
        })
    }
}

impl FittedMbe {
    /// [`MbeEnsemble::from_members`] of members in one precision.
    ///
    /// # Errors
    /// If there are fewer than two members or they differ in precision.
    pub fn from_members(members: Vec<FittedMbeMember>) -> Result<Self> {
        let Some(first) = members.first() else {
            return Err(Error::config(
                "members",
                "an ensemble needs at least 2 members",
            ));
        };
        let what = "model-based members";
        Ok(match first.precision() {
            Precision::F64 => {
                InPrecision::F64(MbeEnsemble::from_members(all_owned_in(what, members)?)?)
            }
            Precision::F32 => {
                InPrecision::F32(MbeEnsemble::from_members(all_owned_in(what, members)?)?)
            }
        })
    }

    /// [`MbeEnsemble::fit_in`] in `precision`.
    ///
    /// # Errors
    /// As [`MbeEnsemble::fit_in`].
    pub fn fit(precision: Precision, fit: &MbeFit<'_>, members: usize) -> Result<Self> {
        Ok(match precision {
            Precision::F64 => InPrecision::F64(MbeEnsemble::fit_in(fit, members)?),
            Precision::F32 => InPrecision::F32(MbeEnsemble::fit_in(fit, members)?),
        })
    }

    /// Number of members.
    pub fn len(&self) -> usize {
        each_precision!(self, e => e.members.len())
    }

    /// Whether the ensemble has no members (never, once built).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The members, each on its own.
    pub fn members(&self) -> Vec<FittedMbeMember> {
        match self {
            InPrecision::F64(e) => e.members.iter().cloned().map(InPrecision::F64).collect(),
            InPrecision::F32(e) => e.members.iter().cloned().map(InPrecision::F32).collect(),
        }
    }

    /// Per member, its learned termination classifier's record (`None` for a member
    /// without a learned classifier).
    pub fn termination_records(&self) -> Vec<Option<TerminationRecord>> {
        each_precision!(self, e => e
            .members
            .iter()
            .map(|m| match &m.ends {
                RolloutEnds::Learned(l) => l.record().cloned(),
                _ => None,
            })
            .collect())
    }

    /// [`MbeEnsemble::predicts_like`] (false across precisions).
    pub fn predicts_like(&self, other: &FittedMbe) -> bool {
        each_precision!(self, e => predicts_like(e, other))
    }

    /// [`MbeEnsemble::shares_transitions`] (false across precisions).
    pub fn shares_transitions(&self, variants: &[&FittedMbe]) -> bool {
        each_precision!(self, e => shares_transitions(e, variants))
    }

    /// [`MbeEnsemble::predict`].
    ///
    /// # Errors
    /// As [`MbeEnsemble::predict`].
    pub fn predict<C: ActionColumn>(
        &self,
        request: &RolloutRequest<'_, C>,
    ) -> Result<MbePredictions<C>> {
        each_precision!(self, e => e.predict(request))
    }

    /// [`MbeEnsemble::predict_shared`] with variants in this ensemble's precision.
    ///
    /// # Errors
    /// If a variant is in another precision, or as [`MbeEnsemble::predict_shared`].
    pub fn predict_shared<C: ActionColumn>(
        &self,
        variants: &[&FittedMbe],
        request: &RolloutRequest<'_, C>,
    ) -> Result<Vec<MbePredictions<C>>> {
        each_precision!(self, e => predict_shared(e, variants, request))
    }

    /// Member `j` of this ensemble and of each of `variants` rolled out together
    /// ([`shared_rollouts`]), one result per ensemble in that order.
    ///
    /// # Errors
    /// If a variant is in another precision or has no member `j`, or as
    /// [`shared_rollouts`].
    pub fn member_rollouts_shared<C: ActionColumn>(
        &self,
        variants: &[&FittedMbe],
        j: usize,
        request: &RolloutRequest<'_, C>,
    ) -> Result<Vec<ModelRollouts<C>>> {
        each_precision!(self, e => member_rollouts_shared(e, variants, j, request))
    }
}

fn predicts_like<T: PrecisionTag>(e: &MbeEnsemble<T>, other: &FittedMbe) -> bool {
    T::select(other).is_some_and(|o| e.predicts_like(o))
}

fn shares_transitions<T: PrecisionTag>(e: &MbeEnsemble<T>, variants: &[&FittedMbe]) -> bool {
    all_in::<T, _>("", variants).is_ok_and(|v| e.shares_transitions(&v))
}

fn predict_shared<T: PrecisionTag, C: ActionColumn>(
    e: &MbeEnsemble<T>,
    variants: &[&FittedMbe],
    request: &RolloutRequest<'_, C>,
) -> Result<Vec<MbePredictions<C>>> {
    e.predict_shared(&all_in::<T, _>("model-based variants", variants)?, request)
}

fn member_rollouts_shared<T: PrecisionTag, C: ActionColumn>(
    e: &MbeEnsemble<T>,
    variants: &[&FittedMbe],
    j: usize,
    request: &RolloutRequest<'_, C>,
) -> Result<Vec<ModelRollouts<C>>> {
    let ensembles = all_in::<T, _>("model-based variants", variants)?;
    let members: Vec<&MbeMember<T>> = std::iter::once(e)
        .chain(ensembles)
        .map(|x| {
            x.members
                .get(j)
                .ok_or_else(|| Error::input("shared rollouts", format!("no member {j}")))
        })
        .collect::<Result<_>>()?;
    shared_rollouts(&members, request)
}
