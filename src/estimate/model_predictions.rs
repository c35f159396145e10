//! Model-based predictions on one evaluation's query sets: `Q_MB` of every member on the
//! tuples (recording each rollout's first `k_max` steps for SSWPR), on SSW's reference
//! set and on the value queries, then every member's `Q_MB` at every member's
//! partial-rollout states. A member's own values there are the tails of its rollouts;
//! only the other members roll out again, each in one lockstep batch.

use serde::{Deserialize, Serialize};

use super::rollout_index::RolloutIndex;
use super::sets::{MethodSets, QuerySets};
use crate::data::ActionColumn;
use crate::env::Task;
use crate::ope::{FittedMbe, MbePredictions, ModelPath, RolloutDiagnostics, RolloutRequest};
use crate::parallel;
use crate::predictions::Predictions;
use crate::progress::Progress;
use crate::seed::Streams;
use crate::states::{Queries, States};
use crate::{Result, Scalar};

/// Model-based member predictions on one evaluation's query sets: the expensive
/// artifact of a run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MbPredictionSet<C: ActionColumn = Vec<usize>> {
    /// `members x tuples`.
    pub tuples: Predictions,
    /// Per member: its rollouts' diagnostics on the tuples.
    pub diagnostics: Vec<RolloutDiagnostics>,
    /// `members x reference`.
    pub reference: Predictions,
    /// `members x value queries`.
    pub values: Predictions,
    /// `members x tuples`: each member's first `k_max` steps from each tuple.
    pub paths: Vec<Vec<ModelPath<C>>>,
    /// `members x rollout states` ([`RolloutIndex`] order): every member's `Q_MB` at
    /// every member's rollout states.
    pub rollout: Predictions,
    /// `members x tuples`: the steps each member's rollout from each tuple took. Not
    /// saved (the paper's run does not read it): empty in a set loaded from disk.
    #[serde(skip)]
    pub tuple_steps: Vec<Vec<usize>>,
    /// Per member: its rollouts' states from the tuples every
    /// [`ModelPredictionRequest::visit_every`] steps. Not saved: empty in a set loaded
    /// from disk.
    #[serde(skip)]
    pub visited: Vec<States>,
}

impl<C: ActionColumn> MbPredictionSet<C> {
    /// The predictions on every set, borrowed.
    pub fn as_sets(&self) -> MethodSets<'_> {
        MethodSets {
            tuples: &self.tuples,
            reference: &self.reference,
            values: &self.values,
            rollout: &self.rollout,
        }
    }
}

/// What [`mb_prediction_set`] computes from (discrete actions unless `C` says otherwise).
pub struct ModelPredictionRequest<'a, C: ActionColumn = Vec<usize>> {
    /// What is known of the task.
    pub task: &'a dyn Task,
    /// The fitted model-based members.
    pub ensemble: &'a FittedMbe,
    /// The evaluation policy the rollouts follow.
    pub policy: &'a C::Policy,
    /// Where predictions are wanted.
    pub sets: QuerySets<'a, C>,
    /// Discount.
    pub gamma: Scalar,
    /// Steps recorded from every tuple for SSWPR.
    pub k_max: usize,
    /// Master seed and label of the rollouts' policy streams.
    pub streams: Streams<'a>,
    /// Advanced once per member after the tuples' rollouts.
    pub progress: &'a dyn Progress,
    /// Queries per lockstep batch ([`RolloutRequest::chunk`]; 0: one batch).
    pub chunk: usize,
    /// Every how many steps the tuples' rollouts keep their states
    /// ([`RolloutRequest::visit_every`]; 0: none).
    pub visit_every: usize,
}

impl<C: ActionColumn> Clone for ModelPredictionRequest<'_, C> {
    fn clone(&self) -> Self {
        *self
    }
}

impl<C: ActionColumn> Copy for ModelPredictionRequest<'_, C> {}

impl<'a, C: ActionColumn> ModelPredictionRequest<'a, C> {
    /// Rollouts of this request's members from `queries`, on the streams `label`.
    fn rollouts<'b>(
        &self,
        queries: Queries<'b, C>,
        label: &'b str,
        (record, visit_every): (usize, usize),
    ) -> RolloutRequest<'b, C>
    where
        'a: 'b,
    {
        RolloutRequest {
            task: self.task,
            policy: self.policy,
            queries,
            gamma: self.gamma,
            streams: Streams::new(self.streams.seed, label),
            record,
            chunk: self.chunk,
            visit_every,
        }
    }
}

impl<C: ActionColumn> std::fmt::Debug for ModelPredictionRequest<'_, C> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ModelPredictionRequest")
            .field("task", &self.task)
            .field("members", &self.ensemble.len())
            .field("policy", &self.policy)
            .field("sets", &self.sets)
            .field("gamma", &self.gamma)
            .field("k_max", &self.k_max)
            .field("streams", &self.streams)
            .field("chunk", &self.chunk)
            .field("visit_every", &self.visit_every)
            .finish_non_exhaustive()
    }
}

/// The model-based predictions of one evaluation (see [`MbPredictionSet`]). The tuples'
/// rollouts draw from the streams `"<label>/member<k>/<i>"`, the reference set's from
/// `"<label>/reference/..."`, the value queries' from `"<label>/values/..."` and member
/// `j`'s rollouts from other members' rollout states from `"<label>/sswpr/member<j>/..."`.
///
/// # Errors
/// If a model fails or a query set does not fit the task.
pub fn mb_prediction_set<C: ActionColumn>(
    request: &ModelPredictionRequest<'_, C>,
) -> Result<MbPredictionSet<C>> {
    let mut one = mb_prediction_sets(request, &[])?;
    // Invariant: mb_prediction_sets returns one set per ensemble, and it got one.
    Ok(one.pop().expect("one ensemble in, one prediction set out"))
}

/// [`mb_prediction_set`] for `request.ensemble` and each of `variants` (the same members
/// under other reward models), in that order. When every variant shares the request
/// ensemble's transition models ([`FittedMbe::shares_transitions`]), each rollout runs
/// once for all of them (their paths are the same; only the rewards differ); otherwise
/// each ensemble rolls out on its own. Either way each set is bit for bit the one
/// [`mb_prediction_set`] gives that ensemble.
///
/// # Errors
/// If a model fails, a query set does not fit the task, or a variant is in another
/// precision.
pub fn mb_prediction_sets<C: ActionColumn>(
    request: &ModelPredictionRequest<'_, C>,
    variants: &[&FittedMbe],
) -> Result<Vec<MbPredictionSet<C>>> {
    let mbe = request.ensemble;
    if !mbe.shares_transitions(variants) {
        let mut sets = mb_prediction_sets(request, &[])?;
        for &ensemble in variants {
            let one = ModelPredictionRequest {
                ensemble,
                ..*request
            };
            sets.extend(mb_prediction_sets(&one, &[])?);
        }
        return Ok(sets);
    }
    let label = request.streams.label;
    let sets = request.sets;
    let (ref_label, values_label) = (format!("{label}/reference"), format!("{label}/values"));
    let shared = |queries, label, record| {
        mbe.predict_shared(variants, &request.rollouts(queries, label, record))
    };
    let on_tuples = shared(sets.tuples, label, (request.k_max, request.visit_every))?;
    let on_ref = shared(sets.reference, &ref_label, (0, 0))?;
    let on_values = shared(sets.values, &values_label, (0, 0))?;
    // The rollout states are the same for every ensemble (shared paths).
    let empty = C::select(sets.tuples.actions, &[]);
    let index = RolloutIndex::with_actions(&on_tuples[0].paths, request.task.state_dim(), empty);
    // Member j's Q_MB at every other member's rollout states (its own are the tails of
    // the rollouts just run), for every ensemble: `per_member[j][e]`.
    let per_member = parallel::try_map_range(mbe.len(), |j| {
        rollout_state_rows(request, variants, (j, &index), &on_tuples)
    })?;
    // Regrouped per ensemble: `rows_of[e][j]`.
    let mut rows_of: Vec<Vec<Vec<Scalar>>> = (0..=variants.len())
        .map(|_| Vec::with_capacity(per_member.len()))
        .collect();
    for rows in per_member {
        for (of, row) in rows_of.iter_mut().zip(rows) {
            of.push(row);
        }
    }
    on_tuples
        .into_iter()
        .zip(on_ref)
        .zip(on_values)
        .zip(rows_of)
        .map(|(((tuples, reference), values), rows)| {
            Ok(MbPredictionSet {
                tuples: tuples.q,
                diagnostics: tuples.diagnostics,
                reference: reference.q,
                values: values.q,
                paths: tuples.paths,
                tuple_steps: tuples.steps,
                visited: tuples.visited,
                rollout: Predictions::from_member_rows(&rows)?,
            })
        })
        .collect()
}

/// Member `j`'s `Q_MB` at every rollout state of `index`, one row per ensemble (the
/// request's, then each variant): the other members' states rolled out once for all
/// ensembles, its own states' values the tails of its tuple rollouts `on_tuples`.
fn rollout_state_rows<C: ActionColumn>(
    request: &ModelPredictionRequest<'_, C>,
    variants: &[&FittedMbe],
    (j, index): (usize, &RolloutIndex<C>),
    on_tuples: &[MbePredictions<C>],
) -> Result<Vec<Vec<Scalar>>> {
    let others: Vec<usize> = (0..index.len()).filter(|&f| index.member[f] != j).collect();
    let states = index.set.states.select(&others);
    let actions = C::select(index.set.actions.rows(), &others);
    let member_label = format!("{}/sswpr/member{j}", request.streams.label);
    let queries = Queries {
        states: &states,
        actions: actions.rows(),
    };
    let runs = request.ensemble.member_rollouts_shared(
        variants,
        j,
        &request.rollouts(queries, &member_label, (0, 0)),
    )?;
    let rows = runs
        .into_iter()
        .zip(on_tuples)
        .map(|(run, tuples)| {
            let mut row = vec![0.0; index.len()];
            for (&f, v) in others.iter().zip(run.q) {
                row[f] = v;
            }
            // Without recorded paths (k_max = 0) member j has no rollout states of its own.
            let own = tuples.paths.get(j).map_or(&[][..], Vec::as_slice);
            for (q, p) in own.iter().enumerate() {
                let off = index.offsets[j][q];
                row[off..off + p.tails.len()].copy_from_slice(&p.tails);
            }
            request.progress.advance();
            row
        })
        .collect();
    Ok(rows)
}
