//! What a run of the protocol produced: one environment's run with one master seed
//! ([`EnvRun`]: its configuration, data statistics, the eight pairs' results and stage
//! times), and one environment's runs over seeds ([`SeedRuns`]). Every report, table and
//! figure reads these; `results.json` and each seed unit's `run.json` hold them.

use serde::{Deserialize, Serialize};

use super::config::ExperimentConfig;
use super::pair::PairResult;
use crate::Scalar;
use crate::data::DataSummary;
use crate::env::EnvId;
use crate::policy::Role;

/// One environment's results.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EnvRun {
    /// The environment.
    pub env: EnvId,
    /// The configuration.
    pub config: ExperimentConfig,
    /// The master seed.
    pub seed: u64,
    /// Table 4 statistics of each behavior data set.
    pub data: Vec<(Role, DataSummaryRecord)>,
    /// The eight pairs.
    pub pairs: Vec<PairResult>,
    /// Wall time per stage, seconds.
    pub timings: Vec<(String, Scalar)>,
    /// Artifacts loaded from earlier runs instead of computed.
    pub reused: usize,
    /// Artifacts computed by this run.
    pub computed: usize,
}

/// Serializable form of [`DataSummary`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DataSummaryRecord {
    /// Transitions.
    pub transitions: usize,
    /// Episodes.
    pub episodes: usize,
    /// Mean steps per episode.
    pub mean_steps: Scalar,
    /// Mean undiscounted return per episode.
    pub mean_return: Scalar,
    /// `(reward, share)` pairs.
    pub reward_shares: Vec<(Scalar, Scalar)>,
}

impl From<DataSummary> for DataSummaryRecord {
    fn from(s: DataSummary) -> Self {
        DataSummaryRecord {
            transitions: s.transitions,
            episodes: s.episodes,
            mean_steps: s.mean_steps,
            mean_return: s.mean_return,
            reward_shares: s.reward_shares,
        }
    }
}

/// One environment's complete runs, one per seed (in seed order).
#[derive(Clone, Debug)]
pub struct SeedRuns {
    /// The environment.
    pub env: EnvId,
    /// The runs.
    pub runs: Vec<EnvRun>,
}

impl EnvRun {
    /// The pair of `behavior` data and `policy`, if the run has it.
    pub fn pair(&self, behavior: Role, policy: Role) -> Option<&PairResult> {
        self.pairs
            .iter()
            .find(|p| p.behavior == behavior && p.policy == policy)
    }
}
