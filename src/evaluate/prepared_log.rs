//! A user's log made ready for the estimators: episodes renumbered, FQE's training and
//! validation split, the initial states the policy's value is computed over (all of
//! them, or a seeded subsample of a log with many episodes), and FQE's view of the data
//! under the policy.

use super::EvaluateConfig;
use crate::data::Dataset;
use crate::data::log::Log;
use crate::env::{Task, UserTask};
use crate::evaluate::EvalPolicy;
use crate::nn::Precision;
use crate::ope::{PreparedFqeData, fqe_split};
use crate::policy::PolicyScratch;
use crate::seed::stream;
use crate::states::QuerySet;
use crate::{Error, Result, Scalar};

/// A checked log ready for fitting: episodes renumbered `0, 1, ...`, FQE's split.
pub(super) struct PreparedLog {
    /// The log's own episode ids, in order (action tables are keyed by them).
    pub(super) original: Vec<usize>,
    /// The renumbered transitions.
    pub(super) data: Dataset,
    /// Row of each episode's first transition.
    pub(super) initial_rows: Vec<usize>,
    /// FQE's training episodes (also the source of SSW's reference set).
    pub(super) train: Dataset,
    /// FQE's validation episodes (the last ones).
    pub(super) val: Dataset,
}

impl PreparedLog {
    pub(super) fn new(mut log: Log, config: &EvaluateConfig) -> Result<Self> {
        let original: Vec<usize> = {
            let mut ids = log.data.episode.clone();
            ids.dedup();
            ids
        };
        let initial_rows = log.initial_rows();
        log.renumber_episodes();
        let episodes = initial_rows.len();
        if episodes < 2 {
            return Err(Error::Parse {
                path: log.source.clone(),
                location: "whole file".into(),
                reason: format!(
                    "{episodes} episode(s): fitting needs at least 2 (training and validation)"
                ),
            });
        }
        let val_episodes = ((episodes as Scalar * config.fqe_val_fraction).round() as usize)
            .clamp(1, episodes - 1);
        let (train, val) = fqe_split(&log.data, val_episodes)?;
        Ok(PreparedLog {
            original,
            data: log.data,
            initial_rows,
            train,
            val,
        })
    }

    pub(super) fn episodes(&self) -> usize {
        self.initial_rows.len()
    }

    /// The episodes whose initial states the policy's value is computed over: every one
    /// when the log has at most `cap`, else `cap` of them drawn from the stream
    /// `(seed, "evaluate/value-states")`, in log order (docs/method.md §14).
    pub(super) fn value_episodes(&self, cap: usize, seed: u64) -> Vec<usize> {
        use rand::seq::SliceRandom;
        let mut episodes: Vec<usize> = (0..self.episodes()).collect();
        if episodes.len() > cap {
            episodes.shuffle(&mut stream(seed, "evaluate/value-states"));
            episodes.truncate(cap);
            episodes.sort_unstable();
        }
        episodes
    }

    /// The initial-state queries of `episodes`: each episode's initial state with every
    /// action the policy can take there, and that action's probability.
    pub(super) fn initial_queries(
        &self,
        task: &dyn Task,
        policy: &EvalPolicy,
        episodes: &[usize],
    ) -> Result<(QuerySet, Vec<Scalar>)> {
        let n_act = task.n_actions();
        let rows: Vec<usize> = episodes.iter().map(|&e| self.initial_rows[e]).collect();
        let starts = self.data.states.select(&rows);
        let mut queries = QuerySet::new(task.state_dim());
        let mut weights = Vec::new();
        match policy.acting() {
            Some(p) => {
                let mut probs = vec![0.0; starts.len() * n_act];
                p.probabilities(starts.view(), &mut PolicyScratch::default(), &mut probs)?;
                for (i, s) in starts.rows().enumerate() {
                    for a in 0..n_act {
                        if probs[i * n_act + a] > 0.0 {
                            queries.push(s, a);
                            weights.push(probs[i * n_act + a]);
                        }
                    }
                }
            }
            None => {
                let t = policy
                    .table()
                    .ok_or_else(|| Error::input("policy", "neither acts nor is an action table"))?;
                for (&e, s) in episodes.iter().zip(starts.rows()) {
                    queries.push(s, t.require(self.original[e], 0, "an initial state")?);
                    weights.push(1.0);
                }
            }
        }
        Ok((queries, weights))
    }

    /// FQE's view of `part` under `policy`: a network's action probabilities at the next
    /// states, or a table's action there.
    pub(super) fn fqe_data(
        &self,
        part: &Dataset,
        task: &UserTask,
        (policy, precision): (&EvalPolicy, Precision),
    ) -> Result<PreparedFqeData> {
        let scaler = task.scaler()?;
        let n_act = task.n_actions();
        match policy {
            EvalPolicy::Network(p) => PreparedFqeData::new(precision, part, &scaler, p),
            EvalPolicy::Program(p) => PreparedFqeData::new(precision, part, &scaler, &**p),
            EvalPolicy::Table(t) => {
                let mut probs = vec![0.0; part.len() * n_act];
                for r in 0..part.len() {
                    if !part.terminated[r] {
                        let a = t.require(
                            self.original[part.episode[r]],
                            part.t[r] + 1,
                            "the next state of a transition that is not terminal",
                        )?;
                        probs[r * n_act + a] = 1.0;
                    }
                }
                PreparedFqeData::with_next_probabilities(precision, part, &scaler, (n_act, probs))
            }
        }
    }
}
