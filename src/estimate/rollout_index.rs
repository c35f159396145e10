//! The recorded partial-rollout states of a query set, flattened into one batch so that
//! every member can be queried at all of them at once.

use crate::ope::ModelPath;
use crate::states::{Queries, QueryColumn, QuerySet, States};

use super::partial_rollouts::RolloutSpan;

/// The partial-rollout states of a query set, flattened: member `i`'s rollout from query
/// `q` contributes its recorded states `s_1, s_2, ...` starting at `offsets[i][q]`.
#[derive(Clone, Debug, PartialEq)]
pub struct RolloutIndex<C: QueryColumn = Vec<usize>> {
    /// Start of each (member, query) rollout's states.
    pub offsets: Vec<Vec<usize>>,
    /// The states, each with the evaluation policy's action there.
    pub set: QuerySet<C>,
    /// The member whose rollout produced each.
    pub member: Vec<usize>,
}

impl RolloutIndex {
    /// Flattens `paths` (`members x queries`) of states with `width` features.
    pub fn new(paths: &[Vec<ModelPath>], width: usize) -> Self {
        RolloutIndex::with_actions(paths, width, Vec::new())
    }
}

impl<C: QueryColumn> RolloutIndex<C> {
    /// Flattens `paths` (`members x queries`) of states with `width` features, whose
    /// actions are of the kind (and width) of `empty`.
    pub fn with_actions(paths: &[Vec<ModelPath<C>>], width: usize, empty: C) -> Self {
        let total: usize = paths.iter().flatten().map(|p| p.states.len()).sum();
        let mut index = RolloutIndex {
            offsets: Vec::with_capacity(paths.len()),
            set: QuerySet {
                states: States::with_capacity(width, total),
                actions: empty,
            },
            member: Vec::with_capacity(total),
        };
        for (i, member_paths) in paths.iter().enumerate() {
            let mut offsets = Vec::with_capacity(member_paths.len());
            for p in member_paths {
                offsets.push(index.set.len());
                index.set.states.extend_from(&p.states);
                index.set.actions.extend_from(p.actions.rows());
                index.member.extend(std::iter::repeat_n(i, p.states.len()));
            }
            index.offsets.push(offsets);
        }
        index
    }

    /// Number of rollout states.
    pub fn len(&self) -> usize {
        self.set.len()
    }

    /// Whether there are none (every rollout ended at its first step).
    pub fn is_empty(&self) -> bool {
        self.set.is_empty()
    }

    /// The rollout states with the policy's action at each, as queries.
    pub fn queries(&self) -> Queries<'_, C> {
        self.set.queries()
    }

    /// Per query, its rollouts (one per member) as SSWPR reads them.
    pub fn spans<'p>(&self, paths: &'p [Vec<ModelPath<C>>]) -> Vec<Vec<RolloutSpan<'p>>> {
        let queries = paths.first().map_or(0, Vec::len);
        (0..queries)
            .map(|q| {
                paths
                    .iter()
                    .zip(&self.offsets)
                    .map(|(member_paths, offsets)| {
                        let p = &member_paths[q];
                        RolloutSpan {
                            discounted_rewards: &p.discounted_rewards,
                            ended_at: p.ended_at,
                            offset: offsets[q],
                            recorded: p.states.len(),
                        }
                    })
                    .collect()
            })
            .collect()
    }
}
