//! FQE in an evaluation, the first Q-estimator ([`FqeEstimator`]): the members fitted
//! on the log's training split for one candidate (each on its own resample under a
//! bootstrap perturbation), their TD checked on the validation split, with the stopping
//! tolerance in the log's reward units; their predictions on every query set.

use super::actions::{self, ActionDraws, EvaluatedActions};
use super::prepared_log::PreparedLog;
use super::q_family::{LogFit, QEstimator, QOutputs, QReport, QResult, QView, Shared};
use super::{EvalPolicy, EvaluateConfig, action_samples};
use crate::data::{ActionColumn, Dataset};
use crate::env::{Task, UserTask};
use crate::estimate::Method;
use crate::ope::{FittedFqe, FqeConfig, FqeFitIn, Perturbation, StepInput};
use crate::parallel;
use crate::progress::Progress;
use crate::states::QuerySet;
use crate::{Error, Result, Scalar};

/// FQE (docs/method.md §5): nothing shared, the members fitted per candidate.
pub(super) struct FqeEstimator;

impl<C: EvaluatedActions> QEstimator<C> for FqeEstimator {
    fn fit_shared(&self, _: &LogFit<'_, C>) -> Result<Shared> {
        Ok(None)
    }

    fn estimate(
        &self,
        _: Option<&(dyn std::any::Any + Send + Sync)>,
        view: &QView<'_, C>,
    ) -> Result<QResult<C>> {
        let (task, config) = (view.task, view.config);
        let fqe = fit_fqe(task, view.log, view.policy, config, view.progress)?;
        let space = task.action_space();
        let on = |q: &QuerySet<C>| fqe.predict_in(q.queries(), space);
        Ok(QResult::Ran(Box::new(QOutputs {
            method: Method::Fqe,
            tuples: on(view.queries)?,
            reference: on(view.reference)?,
            every: view.every.map(on).transpose()?,
            on_bvft: view
                .bvft
                .map(|b| fqe.predict_in(b.queries().queries(), space))
                .transpose()?,
            report: QReport::Fqe(fqe.stops()),
            networks: Some(fqe),
            rollouts: None,
        })))
    }
}

/// Fits the FQE members on the log's training split, checking TD on its validation split.
pub(super) fn fit_fqe<C: EvaluatedActions>(
    task: &UserTask,
    log: &PreparedLog<C>,
    policy: &EvalPolicy,
    config: &EvaluateConfig,
    progress: &dyn Progress,
) -> Result<FittedFqe> {
    let samples = action_samples(config, policy);
    let draws = |label: &'static str| ActionDraws {
        samples,
        seed: config.seed,
        label,
    };
    let steps = step_input(task, config);
    let fqe_data = |part: &Dataset<C>, draws: ActionDraws<'_>| {
        let mut data = C::fqe_data(log, part, (task, policy), config.precision, draws)?;
        data.end_bootstrap_at(&actions::time_up(task, part))?;
        if let Some(input) = steps {
            data.with_steps(&part.t, input)?;
        }
        Ok::<_, Error>(data)
    };
    // The stopping tolerance is per unit of the log's rewards (docs/method.md §14 item 5).
    let mut fqe_config = FqeConfig {
        gamma: task.spec().gamma,
        tol: config.fqe.tol * reward_scale(&log.data),
        ..config.fqe.clone()
    };
    // The propagation floor (docs/method.md §14.23), unless the configuration sets one.
    if fqe_config.min_steps == 0 {
        fqe_config.min_steps = fqe_config.floor_steps(config.fqe_floor, task.horizon());
    }
    let fqe_config = fqe_config.check()?;
    progress.stage("FQE data (the policy at every logged next state)", 2);
    let train = fqe_data(&log.train, draws("evaluate/fqe/train/next-actions"))?;
    progress.advance();
    let val = fqe_data(&log.val, draws("evaluate/fqe/val/next-actions"))?;
    progress.advance();
    let fit = FqeFitIn {
        train: &train,
        val: &val,
        config: &fqe_config,
        seed: config.seed,
        identity: "evaluate/fqe",
    };
    progress.stage("FQE fits (members)", config.members);
    let members = parallel::try_map_range(config.members, |m| {
        let f = match config.perturbation {
            Perturbation::Init => fit.member(m),
            p => {
                let resample = p.member_data(&log.train, (config.seed, fit.identity, m));
                let label = format!("evaluate/fqe/member{m}/next-actions");
                let train = fqe_data(
                    &resample,
                    ActionDraws {
                        label: &label,
                        ..draws("")
                    },
                )?;
                FqeFitIn {
                    train: &train,
                    ..fit
                }
                .member(m)
            }
        };
        progress.advance();
        f
    })?;
    FittedFqe::from_members(task.scaler()?, members)
}

/// The step input FQE reads on `task` under `config` (docs/method.md §14.24), if any.
pub(super) fn step_input(task: &UserTask, config: &EvaluateConfig) -> Option<StepInput> {
    let has_time = task.time_feature().is_some();
    config
        .fqe_time
        .input(has_time, task.horizon(), task.spec().gamma)
}

/// The scale FQE's stopping tolerance is measured in: the mean `|reward|` of the log (1
/// for a log without a nonzero reward).
pub(super) fn reward_scale<A: ActionColumn>(data: &Dataset<A>) -> Scalar {
    let n = data.rewards.len().max(1) as Scalar;
    let scale = data.rewards.iter().map(|r| r.abs()).sum::<Scalar>() / n;
    if scale.is_finite() && scale > 0.0 {
        scale
    } else {
        1.0
    }
}
