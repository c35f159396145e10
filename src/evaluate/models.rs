//! The model-based ensemble in an evaluation, the second Q-estimator
//! ([`ModelBasedEstimator`]): its members fitted on the log's model split once (shared by
//! every candidate), rolled out from one candidate's queries (recording SSWPR's partial
//! rollouts and the states they visit), with what the report and the warnings read of
//! the rollouts.

use std::any::Any;

use super::actions::EvaluatedActions;
use super::prepared_log::{CheckSubsample, PreparedLog};
use super::q_family::{
    LogFit, ModelReport, QEstimator, QOutputs, QReport, QResult, QView, Rollouts, Shared,
};
use super::support;
use super::{EVALUATE_ROLLOUT_CHUNK, EvaluateConfig, empty_like};
use crate::data::ActionColumn;
use crate::env::{Task, UserTask};
use crate::estimate::{
    BvftQueries, Method, ModelPredictionRequest, QuerySets, RolloutIndex, mb_prediction_set,
};
use crate::ope::{
    FittedMbe, FittedMbeMember, FittedNet, MbeConfig, MbeFit, MemberNet, Termination, mbe_split,
};
use crate::parallel;
use crate::predictions::Predictions;
use crate::progress::Progress;
use crate::seed::Streams;
use crate::states::{QuerySet, States};
use crate::{Error, Result};

/// Why the model-based side does not run for an action table.
const NEEDS_ACTING: &str = "the policy is an action table: model-based rollouts visit states \
     outside the log, where only a network policy can act; MB, AVG, SSW, SSWPR and PSSW need \
     a network policy";

/// The model-based members fitted on a log, shared by every candidate.
struct ModelFit {
    mbe: FittedMbe,
    /// Their held-out checks, when a subsample.
    checks: Option<CheckSubsample>,
}

/// The model-based ensemble (docs/method.md §6): the members fitted once per log where a
/// candidate acts in any state, rolled out per candidate.
pub(super) struct ModelBasedEstimator;

impl<C: EvaluatedActions> QEstimator<C> for ModelBasedEstimator {
    fn fit_shared(&self, at: &LogFit<'_, C>) -> Result<Shared> {
        if !at.acting {
            return Ok(None);
        }
        let (mbe, checks) = fit_models(at.task, at.log, at.rule, at.config, at.progress)?;
        Ok(Some(Box::new(ModelFit { mbe, checks })))
    }

    fn estimate(
        &self,
        shared: Option<&(dyn Any + Send + Sync)>,
        view: &QView<'_, C>,
    ) -> Result<QResult<C>> {
        let Some(policy) = C::acting(view.policy) else {
            return Ok(QResult::Skipped(NEEDS_ACTING.to_string()));
        };
        let Some(fit) = shared.and_then(|s| s.downcast_ref::<ModelFit>()) else {
            return Err(Error::config(
                "models",
                "the policy acts in any state but the shared fits hold no model-based \
                 members (fit them with `models` set)",
            ));
        };
        model_based(view, policy, fit).map(|o| QResult::Ran(Box::new(o)))
    }
}

/// The model-based members of `fit` rolled out from the queries of `view` under
/// `policy` (recording SSWPR's partial rollouts), and on BVFT's queries.
fn model_based<C: EvaluatedActions>(
    view: &QView<'_, C>,
    policy: &C::Policy,
    fit: &ModelFit,
) -> Result<QOutputs<C>> {
    let (task, config, progress) = (view.task, view.config, view.progress);
    let mbe = &fit.mbe;
    progress.stage("model rollouts (members)", config.members);
    let no_values = empty_like(view.queries);
    let set = mb_prediction_set(&ModelPredictionRequest {
        task,
        ensemble: mbe,
        policy,
        sets: QuerySets {
            tuples: view.queries.queries(),
            reference: view.reference.queries(),
            values: no_values.queries(),
        },
        gamma: task.spec().gamma,
        k_max: config.k,
        streams: Streams::new(config.seed, "evaluate/mb"),
        progress,
        chunk: EVALUATE_ROLLOUT_CHUNK,
        visit_every: support::visit_every(task.horizon()),
    })?;
    let index = RolloutIndex::with_actions(&set.paths, task.state_dim(), no_values.actions);
    let on_bvft = view
        .bvft
        .map(|b| mb_on_bvft((task, policy), (view.queries, b), config, mbe, progress))
        .transpose()?;
    let mut visited = States::new(task.state_dim());
    for states in &set.visited {
        visited.extend_from(states);
    }
    let report = ModelReport {
        visited,
        diagnostics: set.diagnostics,
        termination: mbe.termination_records(),
        steps: set.tuple_steps,
        checks: fit.checks,
    };
    Ok(QOutputs {
        method: Method::Mb,
        tuples: set.tuples,
        reference: set.reference,
        every: None,
        on_bvft,
        networks: None,
        rollouts: Some(Rollouts {
            paths: set.paths,
            index,
            values: set.rollout,
        }),
        report: QReport::Model(Box::new(report)),
    })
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

/// The model-based members' predictions on BVFT's queries `b`: plain rollouts from their
/// own streams, no partial rollouts recorded.
fn mb_on_bvft<C: EvaluatedActions>(
    (task, policy): (&UserTask, &C::Policy),
    (queries, b): (&QuerySet<C>, &BvftQueries<C>),
    config: &EvaluateConfig,
    mbe: &FittedMbe,
    progress: &dyn Progress,
) -> Result<Predictions> {
    progress.stage("model rollouts for BVFT (members)", config.members);
    let none = empty_like(queries);
    Ok(mb_prediction_set(&ModelPredictionRequest {
        task,
        ensemble: mbe,
        policy,
        sets: QuerySets {
            tuples: b.queries().queries(),
            reference: none.queries(),
            values: none.queries(),
        },
        gamma: task.spec().gamma,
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
fn fit_models<C: EvaluatedActions>(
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
