//! Every estimate of one (behavior data, evaluation policy) pair from its members'
//! predictions: FQE, MB, AVG, SSW, SSWPR (and PSSW, §9.1) on the tuples, their errors, the ablations
//! of docs/method.md §11 and the policy value.

use serde::{Deserialize, Serialize};

use super::ablation::AblationKind;
use super::bvft::{BvftPick, PairBvftSets, bvft_pick};
use super::config::ExperimentConfig;
use super::metrics::mae;
use super::queries::{TupleSet, ValueSet};
use crate::data::Dataset;
use crate::env::Task;
use crate::estimate::combination::fqe_and_mb;
use crate::estimate::opera::{OperaWeighting, two_methods};
use crate::estimate::{
    Combination, MbPredictionSet, Method, MethodMap, PredictionSets, QuerySets, RolloutIndex,
    average, fqe_prediction_sets, query_medians,
};
use crate::ope::{FittedFqe, Perturbation, RewardModel, RolloutDiagnostics, StopReason};
use crate::policy::Role;
use crate::predictions::Predictions;
use crate::states::{QuerySet, States};
use crate::{Error, Result, Scalar};

/// The methods a pair's policy value is estimated by.
pub const VALUE_METHODS: [Method; 4] = [Method::Fqe, Method::Mb, Method::Avg, Method::Ssw];

/// The methods whose errors every pair (and ablation) records.
pub const ERROR_METHODS: [Method; 5] = Method::COMPETING;

/// `v(pi_e)`: the mean over reset states of `Q(s0, pi_e(s0))` (docs/method.md §11),
/// true and estimated.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PolicyValues {
    /// From ground-truth Q.
    pub truth: Scalar,
    /// Per method of [`VALUE_METHODS`]: from the FQE and model-based ensemble medians,
    /// their average and SSW (serialized beside `truth`, by method key).
    #[serde(flatten)]
    pub methods: MethodMap<Scalar>,
    /// Each FQE member's value (what OPERA's bootstrap reads from a bootstrap run).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub fqe_members: Vec<Scalar>,
    /// Each model-based member's value.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub mb_members: Vec<Scalar>,
}

/// One ablation of a pair (Table 8): the estimates under a changed setting.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Ablation {
    /// What changed: `c = 0.15`, `k = 3`, `FQE rule none`, ...
    #[serde(rename = "name")]
    pub kind: AblationKind,
    /// FQE median per tuple (differs from the main run only without the stopping rule).
    pub fqe: Vec<Scalar>,
    /// SSW per tuple.
    pub ssw: Vec<Scalar>,
    /// SSWPR per tuple.
    pub sswpr: Vec<Scalar>,
    /// Mean absolute error per method of [`ERROR_METHODS`] (MB is the main run's, but
    /// for an ablation of the model-based method itself).
    pub mae: MethodMap<Scalar>,
    /// The model-based median per tuple, for an ablation of the model-based method (the
    /// learned termination); absent where MB is the main run's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mb: Option<Vec<Scalar>>,
}

/// A pair's model-based estimates and combinations with another reward model
/// (docs/method.md §7), on the same FQE members and transition nets.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RewardVariant {
    /// The reward model.
    pub reward_model: RewardModel,
    /// Model-based member predictions, `members x tuples`.
    pub mb: Predictions,
    /// SSW per tuple.
    pub ssw: Vec<Scalar>,
    /// SSWPR per tuple.
    pub sswpr: Vec<Scalar>,
    /// The model-based method's instability per tuple.
    pub u_mb: Vec<Scalar>,
    /// Mean absolute error per method of [`ERROR_METHODS`] (FQE is the main run's).
    pub mae: MethodMap<Scalar>,
    /// Per model-based member: its rollouts' diagnostics on the tuples.
    pub mb_diagnostics: Vec<RolloutDiagnostics>,
}

/// Everything computed for one (behavior data, evaluation policy) pair. Serialized
/// flat: each group's fields sit beside the roles in the pair's JSON object.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PairResult {
    /// Whose data the estimators learned from (`b1`, `b2`).
    pub behavior: Role,
    /// The policy evaluated (`e1`, `e2`, `e3`).
    pub policy: Role,
    /// The evaluation tuples and their ground truth.
    #[serde(flatten)]
    pub truth: TupleTruth,
    /// Every method's estimates, errors and ablations (the main reward model's).
    #[serde(flatten)]
    pub estimates: MethodEstimates,
    /// How the members fitted and rolled out.
    #[serde(flatten)]
    pub diagnostics: PairDiagnostics,
    /// The same pair with the other reward models (`ablation_reward_models`).
    pub reward_variants: Vec<RewardVariant>,
}

/// A pair's evaluation tuples with their ground truth.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TupleTruth {
    /// Evaluation tuples' states.
    pub states: States,
    /// Evaluation tuples' actions.
    pub actions: Vec<usize>,
    /// Ground truth per tuple.
    #[serde(rename = "truth")]
    pub q: Vec<Scalar>,
    /// Mean length of the tuples' true episodes (steps from the tuple on).
    #[serde(rename = "truth_mean_steps")]
    pub mean_steps: Scalar,
}

/// A pair's estimates with the main reward model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MethodEstimates {
    /// The main run's reward model.
    pub reward_model: RewardModel,
    /// FQE member predictions, `members x tuples`.
    pub fqe: Predictions,
    /// Model-based member predictions, `members x tuples`.
    pub mb: Predictions,
    /// SSW estimate per tuple.
    pub ssw: Vec<Scalar>,
    /// SSWPR estimate per tuple (horizon `config.sswpr_k`).
    pub sswpr: Vec<Scalar>,
    /// SSWPR's step weights `w_t`, averaged over the tuples.
    pub sswpr_weights: Vec<Scalar>,
    /// FQE's instability `u` per tuple (docs/method.md §9).
    pub u_fqe: Vec<Scalar>,
    /// The model-based method's instability per tuple.
    pub u_mb: Vec<Scalar>,
    /// Mean absolute error per method of [`ERROR_METHODS`].
    pub mae: MethodMap<Scalar>,
    /// The ablations of docs/method.md §11, in configuration order: each `c`, each `k`,
    /// then each FQE ablation (without its stopping rule, keeping its lowest-TD network),
    /// then the model-based method with its termination learned (§7a).
    pub ablations: Vec<Ablation>,
    /// Policy value `v(pi_e)` over the reset states (beyond the paper).
    pub values: PolicyValues,
    /// BVFT's choice among the members and medians (docs/method.md §16); absent when the
    /// run scored no BVFT subsample (`bvft_transitions` 0, or results from before BVFT).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bvft: Option<BvftPick>,
    /// OPERA's weights over FQE and MB from this run's own members (docs/method.md §15),
    /// in a run whose members are bootstrap refits (`perturbation` bootstrap) only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub opera: Option<OperaWeighting>,
    /// PSSW per tuple (docs/method.md §9.1), our variant beyond the paper, reported in
    /// its own table (`variants.csv`); absent in results from before it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pssw: Option<Vec<Scalar>>,
}

impl MethodEstimates {
    /// The ablation of `kind`, if the run has it.
    pub fn ablation(&self, kind: AblationKind) -> Option<&Ablation> {
        self.ablations.iter().find(|a| a.kind == kind)
    }
}

impl PairResult {
    /// `behavior/policy`, e.g. `b1/e2`.
    pub fn name(&self) -> String {
        format!("{}/{}", self.behavior, self.policy)
    }
}

/// How a pair's members fitted and rolled out.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PairDiagnostics {
    /// Per FQE member: why and when it stopped.
    pub fqe_stops: Vec<(StopReason, usize)>,
    /// Per model-based member: its rollouts' diagnostics on the tuples.
    pub mb_diagnostics: Vec<RolloutDiagnostics>,
}

/// What one pair's estimates are computed from.
#[derive(Clone, Copy, Debug)]
pub struct PairInputs<'a> {
    /// The task.
    pub task: &'a dyn Task,
    /// The FQE ensemble with the configured stopping and keep rules.
    pub fqe: &'a FittedFqe,
    /// FQE ensembles under other rules, each with its ablation (`FQE rule none`,
    /// `FQE keep lowest_td`), in the order they are reported.
    pub fqe_ablations: &'a [(AblationKind, &'a FittedFqe)],
    /// The model-based predictions on every set, per reward model (the main one first).
    pub mb: &'a [(RewardModel, &'a MbPredictionSet)],
    /// The main reward model's predictions with each member's termination learned from
    /// the data (the `MB termination learned` ablation), if it was run.
    pub mb_learned_termination: Option<&'a MbPredictionSet>,
    /// The evaluation tuples with ground truth.
    pub tuples: &'a TupleSet,
    /// The policy-value queries with ground truth.
    pub values: &'a ValueSet,
    /// SSW's reference set.
    pub reference: &'a QuerySet,
    /// BVFT's subsamples of the pair's behavior data with the main model-based
    /// members' values on them, and that data, if BVFT runs.
    pub bvft: Option<(&'a PairBvftSets, &'a Dataset)>,
    /// The run's configuration.
    pub config: &'a ExperimentConfig,
    /// `(behavior role, evaluation role)`.
    pub roles: (Role, Role),
}

/// A pair's predictions with one reward model, shared by its estimates and ablations.
struct PairState<'a> {
    inputs: &'a PairInputs<'a>,
    /// The model-based predictions.
    mb: &'a MbPredictionSet,
    index: RolloutIndex,
    /// The model-based median per tuple (the same in every ablation).
    mb_med: Vec<Scalar>,
}

/// A combination of the paper's two methods, FQE then MB, by name.
struct PairCombination {
    ssw: Vec<Scalar>,
    u_fqe: Vec<Scalar>,
    u_mb: Vec<Scalar>,
    value_ssw: Vec<Scalar>,
    sswpr: Vec<Vec<Scalar>>,
    sswpr_weights: Vec<Vec<Scalar>>,
    pssw: Vec<Scalar>,
}

impl PairCombination {
    /// The pair's combination from the generic one of `[FQE, MB]`.
    fn of(c: Combination) -> Result<Self> {
        let [u_fqe, u_mb] = <[_; 2]>::try_from(c.instability)
            .map_err(|u| crate::Error::shape("the pair's instabilities", 2, u.len()))?;
        Ok(PairCombination {
            ssw: c.ssw,
            u_fqe,
            u_mb,
            value_ssw: c.value_ssw,
            sswpr: c.sswpr,
            sswpr_weights: c.sswpr_weights,
            pssw: c.pssw,
        })
    }
}

impl PairState<'_> {
    fn sets(&self) -> QuerySets<'_> {
        QuerySets {
            tuples: self.inputs.tuples.queries(),
            reference: self.inputs.reference.queries(),
            values: self.inputs.values.queries(),
        }
    }

    /// SSW at quantile level `c` and SSWPR for the horizons `ks`, from FQE's `fqe`.
    fn combine(&self, fqe: &PredictionSets, c: Scalar, ks: &[usize]) -> Result<PairCombination> {
        let c = fqe_and_mb(
            (fqe.as_sets(), self.mb.as_sets()),
            (&self.mb.paths, &self.index),
            ks,
            (c, self.inputs.config.gamma),
        )?;
        PairCombination::of(c)
    }

    /// MAE of every method of [`ERROR_METHODS`] given FQE's medians, SSW and SSWPR
    /// (MB's is fixed).
    fn errors(&self, fqe: &[Scalar], ssw: &[Scalar], sswpr: &[Scalar]) -> MethodMap<Scalar> {
        let truth = &self.inputs.tuples.truth;
        MethodMap::from_iter([
            (Method::Fqe, mae(fqe, truth)),
            (Method::Mb, mae(&self.mb_med, truth)),
            (Method::Avg, mae(&average(fqe, &self.mb_med), truth)),
            (Method::Ssw, mae(ssw, truth)),
            (Method::Sswpr, mae(sswpr, truth)),
        ])
    }

    /// The `c` and `k` ablations (from the main combination and FQE ensemble), then each
    /// FQE ablation (everything downstream recomputed).
    fn ablations(
        &self,
        fqe_main: &PredictionSets,
        main: &PairCombination,
    ) -> Result<Vec<Ablation>> {
        let config = self.inputs.config;
        let fqe_med = query_medians(&fqe_main.tuples);
        let mut out = Vec::new();
        for &c in &config.ablation_c {
            let a = self.combine(fqe_main, c, &[config.sswpr_k])?;
            out.push(self.ablation(AblationKind::C(c), fqe_med.clone(), a));
        }
        for (h, &k) in config.ablation_k.iter().enumerate() {
            let sswpr = main.sswpr[h + 1].clone();
            out.push(Ablation {
                kind: AblationKind::K(k),
                fqe: fqe_med.clone(),
                mae: self.errors(&fqe_med, &main.ssw, &sswpr),
                ssw: main.ssw.clone(),
                sswpr,
                mb: None,
            });
        }
        for &(kind, ensemble) in self.inputs.fqe_ablations {
            let f = fqe_prediction_sets(ensemble, self.sets(), &self.index)?;
            let a = self.combine(&f, config.c, &[config.sswpr_k])?;
            out.push(self.ablation(kind, query_medians(&f.tuples), a));
        }
        if let Some(learned) = self.inputs.mb_learned_termination {
            // The main FQE members at the learned rule's rollout states.
            let state = PairState::new(self.inputs, learned);
            let f = fqe_prediction_sets(self.inputs.fqe, state.sets(), &state.index)?;
            let a = state.combine(&f, config.c, &[config.sswpr_k])?;
            let kind = AblationKind::MbTerminationLearned;
            let mut row = state.ablation(kind, fqe_med.clone(), a);
            row.mb = Some(state.mb_med.clone());
            out.push(row);
        }
        Ok(out)
    }

    /// An ablation from its FQE medians and a combination at the main horizon.
    fn ablation(&self, kind: AblationKind, fqe: Vec<Scalar>, a: PairCombination) -> Ablation {
        let sswpr = a.sswpr.into_iter().next().unwrap_or_default();
        Ablation {
            mae: self.errors(&fqe, &a.ssw, &sswpr),
            kind,
            fqe,
            ssw: a.ssw,
            sswpr,
            mb: None,
        }
    }

    /// `v(pi_e)` per method over the reset states.
    fn policy_values(&self, fqe_main: &PredictionSets, main: &PairCombination) -> PolicyValues {
        let values = self.inputs.values;
        let v_fqe = query_medians(&fqe_main.values);
        let v_mb = query_medians(&self.mb.values);
        PolicyValues {
            truth: values.value(&values.truth),
            methods: MethodMap::from_iter([
                (Method::Fqe, values.value(&v_fqe)),
                (Method::Mb, values.value(&v_mb)),
                (Method::Avg, values.value(&average(&v_fqe, &v_mb))),
                (Method::Ssw, values.value(&main.value_ssw)),
            ]),
            fqe_members: member_values(&fqe_main.values, values),
            mb_members: member_values(&self.mb.values, values),
        }
    }
}

/// Each member's `v(pi_e)` from its predictions at the value queries.
fn member_values(p: &Predictions, values: &ValueSet) -> Vec<Scalar> {
    (0..p.members())
        .map(|k| values.value(&p.member(k).collect::<Vec<_>>()))
        .collect()
}

impl<'a> PairState<'a> {
    fn new(inputs: &'a PairInputs<'a>, mb: &'a MbPredictionSet) -> Self {
        PairState {
            inputs,
            mb,
            index: RolloutIndex::new(&mb.paths, inputs.task.state_dim()),
            mb_med: query_medians(&mb.tuples),
        }
    }
}

/// Every estimate and ablation of one pair from its members' predictions.
///
/// # Errors
/// If there is no model-based set, or the predictions do not fit the tuples.
pub fn pair_result(inputs: &PairInputs<'_>) -> Result<PairResult> {
    let config = inputs.config;
    let fqe = inputs.fqe;
    let &(reward_model, mb) = inputs
        .mb
        .first()
        .ok_or_else(|| Error::input("pair", "no model-based predictions"))?;
    let state = PairState::new(inputs, mb);
    let fqe_main = fqe_prediction_sets(fqe, state.sets(), &state.index)?;
    // Main: the configured c and k, and the k ablations from the same rollouts.
    let mut ks = vec![config.sswpr_k];
    ks.extend(&config.ablation_k);
    let main = state.combine(&fqe_main, config.c, &ks)?;
    let ablations = state.ablations(&fqe_main, &main)?;
    let values = state.policy_values(&fqe_main, &main);
    let opera = match config.perturbation {
        Perturbation::Bootstrap => opera_of(&values, &values),
        Perturbation::Init => None,
    };
    let fqe_med = query_medians(&fqe_main.tuples);
    let reward_variants = inputs.mb[1..]
        .iter()
        .map(|&(model, mb)| reward_variant(inputs, fqe, (model, mb), &fqe_med))
        .collect::<Result<_>>()?;
    let bvft = inputs
        .bvft
        .map(|(sets, data)| bvft_pick(sets, fqe, data, config.gamma))
        .transpose()?;
    let sswpr = main.sswpr[0].clone();
    let tuples = inputs.tuples;
    Ok(PairResult {
        behavior: inputs.roles.0,
        policy: inputs.roles.1,
        truth: TupleTruth {
            states: tuples.states.clone(),
            actions: tuples.actions.clone(),
            q: tuples.truth.clone(),
            mean_steps: tuples.truth_steps.iter().sum::<Scalar>()
                / tuples.truth_steps.len().max(1) as Scalar,
        },
        estimates: MethodEstimates {
            reward_model,
            mae: state.errors(&fqe_med, &main.ssw, &sswpr),
            fqe: fqe_main.tuples,
            mb: mb.tuples.clone(),
            sswpr,
            sswpr_weights: main.sswpr_weights[0].clone(),
            ssw: main.ssw,
            u_fqe: main.u_fqe,
            u_mb: main.u_mb,
            ablations,
            values,
            bvft,
            opera,
            pssw: Some(main.pssw),
        },
        diagnostics: PairDiagnostics {
            fqe_stops: fqe.stops(),
            mb_diagnostics: mb.diagnostics.clone(),
        },
        reward_variants,
    })
}

/// OPERA's weights over FQE and MB (docs/method.md §15) from `members`' member values
/// (bootstrap refits) around `full`'s medians' values, with the value they give `full`'s
/// medians: within a bootstrap run both are the pair's own values; an init run borrows
/// the members of the bootstrap run of its seed. `None` without member values (results
/// written before they were recorded), or when the weights cannot be solved.
pub fn opera_of(full: &PolicyValues, members: &PolicyValues) -> Option<OperaWeighting> {
    two_methods(
        (full.methods[Method::Fqe], full.methods[Method::Mb]),
        (&members.fqe_members, &members.mb_members),
    )
}

/// The pair's estimates with another reward model's predictions `mb` (FQE at that
/// model's rollout states; FQE's medians on the tuples are `fqe_med`).
fn reward_variant(
    inputs: &PairInputs<'_>,
    fqe: &FittedFqe,
    (reward_model, mb): (RewardModel, &MbPredictionSet),
    fqe_med: &[Scalar],
) -> Result<RewardVariant> {
    let config = inputs.config;
    let state = PairState::new(inputs, mb);
    let f = fqe_prediction_sets(fqe, state.sets(), &state.index)?;
    let c = state.combine(&f, config.c, &[config.sswpr_k])?;
    let sswpr = c.sswpr.into_iter().next().unwrap_or_default();
    Ok(RewardVariant {
        reward_model,
        mae: state.errors(fqe_med, &c.ssw, &sswpr),
        mb: mb.tuples.clone(),
        ssw: c.ssw,
        sswpr,
        u_mb: c.u_mb,
        mb_diagnostics: mb.diagnostics.clone(),
    })
}
