//! The model-based side of one policy's evaluation: fitting the members on the log's
//! model split (shared by every candidate), rolling them out from the queries, and
//! combining their predictions with FQE's (SSW, SSWPR, PSSW), with what the warnings and
//! the intervals read of them.

use super::actions::EvaluatedActions;
use super::prepared_log::{CheckSubsample, PreparedLog};
use super::support::{self, StateSupport};
use super::{EVALUATE_ROLLOUT_CHUNK, EvaluateConfig, empty_like, intervals};
use crate::data::ActionColumn;
use crate::env::{Task, UserTask};
use crate::estimate::combination::fqe_and_mb;
use crate::estimate::{
    BvftQueries, ModelPredictionRequest, PredictionSets, QuerySets, RolloutIndex,
    mb_prediction_set, query_summaries,
};
use crate::ope::{
    FittedFqe, FittedMbe, FittedMbeMember, FittedNet, MbeConfig, MbeFit, MemberNet,
    RolloutDiagnostics, Termination, TerminationRecord, mbe_split,
};
use crate::parallel;
use crate::predictions::Predictions;
use crate::progress::Progress;
use crate::seed::Streams;
use crate::states::{QuerySet, States};
use crate::{Error, Result, Scalar};

/// The model-based side of an evaluation, per query.
pub(super) struct ModelBased {
    /// Member predictions on every query.
    pub(super) tuples: Predictions,
    /// The members' rollout states from the queries, every
    /// [`support::visit_every`] steps, member after member.
    pub(super) visited: States,
    /// Member predictions on BVFT's queries (empty without BVFT).
    pub(super) on_bvft: Predictions,
    pub(super) median: Vec<Scalar>,
    pub(super) diagnostics: Vec<RolloutDiagnostics>,
    /// Per member, its learned termination classifier's record.
    pub(super) termination: Vec<Option<TerminationRecord>>,
    /// Per member, per tuple: the steps of its rollout.
    pub(super) steps: Vec<Vec<usize>>,
    pub(super) std: Vec<Scalar>,
    pub(super) ssw: Vec<Scalar>,
    pub(super) sswpr: Vec<Scalar>,
    /// Each refit's SSWPR per tuple (docs/method.md §18).
    pub(super) sswpr_refits: Predictions,
    pub(super) alpha: Vec<Scalar>,
    pub(super) pssw: Vec<Scalar>,
    pub(super) pssw_alpha: Vec<Scalar>,
}

impl ModelBased {
    /// How its rollouts' kept states sit against the states of `log`.
    pub(super) fn rollout_states<A: ActionColumn>(
        &self,
        log: &PreparedLog<A>,
    ) -> Option<StateSupport> {
        log.state_reference()?
            .support(&log.data.states, &self.visited)
    }

    /// What the value's refits read of it.
    pub(super) fn refits(&self) -> intervals::ModelRefits<'_> {
        intervals::ModelRefits {
            members: &self.tuples,
            alpha: &self.alpha,
            pssw_alpha: &self.pssw_alpha,
            sswpr: &self.sswpr_refits,
        }
    }
}

/// What the model-based side of an evaluation starts from.
pub(super) struct ModelBasedInputs<'a, C: EvaluatedActions> {
    pub(super) task: &'a UserTask,
    pub(super) policy: &'a C::Policy,
    /// Every query: the initial-state ones, then the user's.
    pub(super) queries: &'a QuerySet<C>,
    /// SSW's reference set.
    pub(super) reference: &'a QuerySet<C>,
    /// The fitted FQE members and their predictions on `queries`.
    pub(super) fqe: (&'a FittedFqe, &'a Predictions),
    pub(super) config: &'a EvaluateConfig,
    /// BVFT's queries, if it runs.
    pub(super) bvft: Option<&'a BvftQueries<C>>,
    pub(super) progress: &'a dyn Progress,
}

/// The model-based side of an evaluation: roll the fitted members `mbe` out (recording
/// SSWPR's partial rollouts) and combine with FQE's predictions on the queries.
pub(super) fn model_based<C: EvaluatedActions>(
    inputs: &ModelBasedInputs<'_, C>,
    mbe: &FittedMbe,
) -> Result<ModelBased> {
    let (task, config, progress) = (inputs.task, inputs.config, inputs.progress);
    let gamma = task.spec().gamma;
    progress.stage("model rollouts (members)", config.members);
    let no_values = empty_like(inputs.queries);
    let set = mb_prediction_set(&ModelPredictionRequest {
        task,
        ensemble: mbe,
        policy: inputs.policy,
        sets: QuerySets {
            tuples: inputs.queries.queries(),
            reference: inputs.reference.queries(),
            values: no_values.queries(),
        },
        gamma,
        k_max: config.k,
        streams: Streams::new(config.seed, "evaluate/mb"),
        progress,
        chunk: EVALUATE_ROLLOUT_CHUNK,
        visit_every: support::visit_every(task.horizon()),
    })?;
    let index = RolloutIndex::with_actions(&set.paths, task.state_dim(), no_values.actions);
    let (fqe, q_fqe) = inputs.fqe;
    let space = task.action_space();
    let fqe_sets = PredictionSets {
        tuples: q_fqe.clone(),
        reference: fqe.predict_in(inputs.reference.queries(), space)?,
        values: Predictions::zeros(config.members, 0),
        rollout: fqe.predict_in(index.queries(), space)?,
    };
    let comb = fqe_and_mb(
        (fqe_sets.as_sets(), set.as_sets()),
        (&set.paths, &index),
        &[config.k],
        (config.c, gamma),
    )?;
    let [_, alpha] = weights_of_pair(comb.weights)?;
    let [_, pssw_alpha] = weights_of_pair(comb.pssw_weights)?;
    let (median, std) = query_summaries(&set.tuples);
    let on_bvft = mb_on_bvft(inputs, mbe)?;
    let mut visited = States::new(task.state_dim());
    for states in &set.visited {
        visited.extend_from(states);
    }
    Ok(ModelBased {
        tuples: set.tuples.clone(),
        visited,
        on_bvft,
        median,
        std,
        termination: mbe.termination_records(),
        steps: set.tuple_steps,
        diagnostics: set.diagnostics,
        sswpr: comb.sswpr.into_iter().next().unwrap_or_default(),
        sswpr_refits: comb
            .sswpr_refits
            .into_iter()
            .next()
            .unwrap_or_else(|| Predictions::zeros(config.members, 0)),
        ssw: comb.ssw,
        alpha,
        pssw: comb.pssw,
        pssw_alpha,
    })
}

/// FQE's and MB's weights per query, from a combination of the two.
fn weights_of_pair(weights: Vec<Vec<Scalar>>) -> Result<[Vec<Scalar>; 2]> {
    <[_; 2]>::try_from(weights).map_err(|w| Error::shape("SSW weights", 2, w.len()))
}

/// Every member of the model-based fit `fit`, each of its networks fitted as its own
/// parallel unit (a member's transition model, reward model and classifier train at once
/// on different cores: bit for bit the member fitted in one go), each member on its own
/// resample of the training split under a bootstrap perturbation.
pub(super) fn model_based_fits<A: ActionColumn>(
    fit: &MbeFit<'_, A>,
    (rule, config): (Termination, &EvaluateConfig),
    progress: &dyn Progress,
) -> Result<FittedMbe> {
    let nets = MemberNet::of(config.mbe.reward_model, rule);
    let resample = |m: usize| {
        config
            .perturbation
            .member_data(fit.train, (config.seed, fit.identity, m))
    };
    progress.stage(
        "model-based fits (member x network)",
        config.members * nets.len(),
    );
    let fitted = parallel::try_map_range(config.members * nets.len(), |u| {
        let (m, net) = (u / nets.len(), nets[u % nets.len()]);
        let train = resample(m);
        let member_fit = MbeFit {
            train: &train,
            ..*fit
        };
        let f = member_fit.with_member(m, |mf| FittedNet::fit(net, config.precision, mf));
        progress.advance();
        f
    })?;
    let mut fitted = fitted.into_iter();
    let members = (0..config.members)
        .map(|m| {
            let member_nets = fitted.by_ref().take(nets.len()).collect();
            FittedMbeMember::from_nets(member_nets, rule, &resample(m), fit.task)
        })
        .collect::<Result<_>>()?;
    FittedMbe::from_members(members)
}

/// The model-based members' predictions on BVFT's queries (none without BVFT): plain
/// rollouts from their own streams, no partial rollouts recorded.
pub(super) fn mb_on_bvft<C: EvaluatedActions>(
    inputs: &ModelBasedInputs<'_, C>,
    mbe: &FittedMbe,
) -> Result<Predictions> {
    let (config, progress) = (inputs.config, inputs.progress);
    let Some(b) = inputs.bvft else {
        return Ok(Predictions::zeros(config.members, 0));
    };
    progress.stage("model rollouts for BVFT (members)", config.members);
    let none = empty_like(inputs.queries);
    Ok(mb_prediction_set(&ModelPredictionRequest {
        task: inputs.task,
        ensemble: mbe,
        policy: inputs.policy,
        sets: QuerySets {
            tuples: b.queries().queries(),
            reference: none.queries(),
            values: none.queries(),
        },
        gamma: inputs.task.spec().gamma,
        k_max: 0,
        streams: Streams::new(config.seed, "evaluate/bvft-mb"),
        progress,
        chunk: EVALUATE_ROLLOUT_CHUNK,
        visit_every: 0,
    })?
    .tuples)
}

/// The model-based members of an evaluation, fitted on the log's model split with the
/// rollouts' termination rule `rule`: they depend on the log alone, not on the policy.
pub(super) fn fit_models<C: EvaluatedActions>(
    task: &UserTask,
    log: &PreparedLog<C>,
    rule: Termination,
    config: &EvaluateConfig,
    progress: &dyn Progress,
) -> Result<(FittedMbe, Option<CheckSubsample>)> {
    let (mtrain, mval) = mbe_split(&log.data, config.mbe.val_fraction, config.seed)?;
    let (mval, checks) = CheckSubsample::of(mval, config, "evaluate/mbe/checks");
    let mbe_config = MbeConfig {
        termination: rule,
        ..config.mbe.clone()
    }
    .check()?;
    let fit = MbeFit {
        train: &mtrain,
        val: &mval,
        task,
        config: &mbe_config,
        seed: config.seed,
        identity: "evaluate/mbe",
    };
    Ok((model_based_fits(&fit, (rule, config), progress)?, checks))
}
