//! The five policies of an environment, trained, picked and stored as fixtures.
//!
//! [`train_policies`] trains DQN from two seeds (in parallel), evaluates every
//! snapshot, picks `b1, b2, e1, e2, e3` ([`super::roles`]) and returns one
//! [`PolicyFixture`] per role. A fixture records the network, its epsilon, the seeds,
//! the training steps, the recipe and its online value, so the pipeline never retrains
//! and a rerun with the same seed reproduces the same files.

use serde::{Deserialize, Serialize};

use super::QPolicy;
use super::dqn::{self, DqnConfig, Snapshot, TrainProgress};
use super::roles::{Candidate, Role, RolePick, pick_roles};
use super::rollout::{EpisodeRequest, Starts, run_episodes};
use crate::checked::Checked;
use crate::env::{EnvId, Environment};
use crate::parallel;
use crate::seed::{Streams, derive_seed};
use crate::{Error, Result, Scalar};

/// How the five policies are produced.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainPoliciesConfig {
    /// The DQN recipe.
    pub dqn: DqnConfig,
    /// Number of training seeds.
    pub seeds: usize,
    /// Episodes per snapshot evaluation (and for each fixture's online value).
    pub eval_episodes: usize,
    /// Random-action probability of behavior policies.
    pub behavior_epsilon: Scalar,
    /// How far below `b1`'s value `b2` may be.
    pub b2_window: Scalar,
}

impl TrainPoliciesConfig {
    /// The configuration of docs/method.md §4 for `env`.
    pub fn for_env(env: EnvId) -> Self {
        TrainPoliciesConfig {
            dqn: DqnConfig::for_env(env),
            seeds: 2,
            eval_episodes: 1000,
            behavior_epsilon: 0.25,
            b2_window: 10.0,
        }
    }

    /// Validates every field; [`train_policies`] takes the result.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] naming the first field out of range.
    pub fn check(&self) -> Result<Checked<TrainPoliciesConfig>> {
        self.dqn.check()?;
        if self.seeds == 0 {
            return Err(Error::config("seeds", "need at least one training seed"));
        }
        if self.eval_episodes == 0 {
            return Err(Error::config("eval_episodes", "must be at least 1"));
        }
        if !(0.0..=1.0).contains(&self.behavior_epsilon) {
            return Err(Error::config("behavior_epsilon", "must lie in [0, 1]"));
        }
        Ok(Checked::after_check(self.clone()))
    }
}

/// One of the five policies of an environment, as stored in
/// `fixtures/policies/<env>/<role>.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PolicyFixture {
    /// The environment.
    pub env: EnvId,
    /// Which of the five it is.
    pub role: Role,
    /// Random-action probability (0.25 for behavior policies, 0 for evaluation ones).
    pub epsilon: Scalar,
    /// The master seed of the `train-policies` run.
    pub master_seed: u64,
    /// The DQN training seed (derived from the master seed and the seed index).
    pub train_seed: u64,
    /// Environment steps of training when the snapshot was taken.
    pub training_steps: usize,
    /// Mean discounted return of this policy from reset over `value_episodes` episodes.
    pub online_value: Scalar,
    /// Episodes behind `online_value`.
    pub value_episodes: usize,
    /// Share of this policy's steps with reward below -1 in those episodes.
    pub hazard_share: Scalar,
    /// How the policies were trained and picked.
    pub recipe: TrainPoliciesConfig,
    /// The policy itself.
    pub policy: QPolicy,
}

/// Everything a `train-policies` run produced.
#[derive(Clone, Debug)]
pub struct TrainedPolicies {
    /// The five fixtures, in role order `b1, b2, e1, e2, e3`.
    pub fixtures: Vec<PolicyFixture>,
    /// Every evaluated snapshot.
    pub candidates: Vec<Candidate>,
    /// The role assignment (with whether the roles of docs/method.md §4 are met).
    pub pick: RolePick,
}

/// The training seed of seed index `k` under `master`.
pub fn train_seed(env: EnvId, master: u64, k: usize) -> u64 {
    derive_seed(master, &format!("policies/{env}/seed{k}"))
}

/// Trains, evaluates and picks the five policies of `env` (see the module docs).
/// `progress(seed_index, p)` is called during training (from several threads).
pub fn train_policies(
    env_id: EnvId,
    config: &Checked<TrainPoliciesConfig>,
    master: u64,
    progress: &(dyn Fn(usize, TrainProgress) + Sync),
    on_evaluate: &(dyn Fn(usize, usize) + Sync),
) -> Result<TrainedPolicies> {
    // Checked with the whole configuration.
    let dqn = config.dqn.check()?;
    let env = env_id.env();
    let runs: Vec<Result<Vec<Snapshot>>> = parallel::map_range(config.seeds, |k| {
        dqn::train(env, &dqn, train_seed(env_id, master, k), &mut |p| {
            progress(k, p)
        })
    });
    let mut snaps: Vec<(usize, Snapshot)> = Vec::new();
    for (k, r) in runs.into_iter().enumerate() {
        snaps.extend(r?.into_iter().map(|s| (k, s)));
    }
    let total = snaps.len();
    let done = std::sync::atomic::AtomicUsize::new(0);
    let candidates: Vec<Candidate> = parallel::try_map(&snaps, |(k, s)| {
        let c = evaluate_snapshot(env, config, master, *k, s);
        let n = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
        on_evaluate(n, total);
        c
    })?;
    let pick = pick_roles(&candidates, config.b2_window).ok_or_else(|| {
        Error::config(
            "dqn.snapshot_every",
            format!("{total} snapshots: need at least 5 to pick five policies"),
        )
    })?;
    let fixtures = Role::ALL
        .iter()
        .map(|&role| {
            let i = pick.candidate(role);
            let behavior = role.is_behavior();
            let (k, snap) = &snaps[i];
            let c = &candidates[i];
            let epsilon = if behavior {
                config.behavior_epsilon
            } else {
                0.0
            };
            Ok(PolicyFixture {
                env: env_id,
                role,
                epsilon,
                master_seed: master,
                train_seed: train_seed(env_id, master, *k),
                training_steps: snap.step,
                online_value: if behavior {
                    c.behavior_value
                } else {
                    c.greedy_value
                },
                value_episodes: config.eval_episodes,
                hazard_share: if behavior {
                    c.hazard_share
                } else {
                    c.greedy_hazard
                },
                recipe: (**config).clone(),
                policy: dqn::snapshot_policy(env, snap, epsilon)?,
            })
        })
        .collect::<Result<_>>()?;
    Ok(TrainedPolicies {
        fixtures,
        candidates,
        pick,
    })
}

/// Greedy and behavior values of one snapshot, on shared evaluation streams.
fn evaluate_snapshot(
    env: &dyn Environment,
    config: &TrainPoliciesConfig,
    master: u64,
    k: usize,
    snap: &Snapshot,
) -> Result<Candidate> {
    let label = format!("policies/{}/eval", env.name());
    let gamma = config.dqn.gamma;
    let mut out = [0.0; 2];
    let mut hazard = [0.0; 2];
    for (j, eps) in [0.0, config.behavior_epsilon].into_iter().enumerate() {
        let policy = dqn::snapshot_policy(env, snap, eps)?;
        let eps_out = run_episodes(&EpisodeRequest {
            env,
            policy: &policy,
            starts: Starts::Reset(config.eval_episodes),
            gamma,
            streams: Streams::new(master, &label),
            record: true,
        })?;
        out[j] =
            eps_out.iter().map(|o| o.discounted_return).sum::<Scalar>() / eps_out.len() as Scalar;
        let steps: usize = eps_out.iter().map(|o| o.steps).sum();
        let bad: usize = eps_out
            .iter()
            .map(|o| o.trajectory.iter().filter(|s| s.reward < -1.0).count())
            .sum();
        hazard[j] = bad as Scalar / steps.max(1) as Scalar;
    }
    Ok(Candidate {
        seed: k as u64,
        step: snap.step,
        greedy_value: out[0],
        behavior_value: out[1],
        hazard_share: hazard[1],
        greedy_hazard: hazard[0],
    })
}

#[cfg(feature = "json")]
impl PolicyFixture {
    /// Writes the fixture as JSON, atomically.
    pub fn save(&self, path: &std::path::Path) -> Result<()> {
        crate::artifact::save_json(path, self)
    }

    /// Reads a fixture written by [`save`](Self::save); the network is validated against
    /// its environment.
    pub fn load(path: &std::path::Path) -> Result<Self> {
        let fixture: PolicyFixture = crate::artifact::load_json(path)?;
        let env = fixture.env.env();
        if fixture.policy.net.inputs() != env.state_dim()
            || fixture.policy.net.outputs() != env.n_actions()
        {
            return Err(Error::shape(
                format!("{}: policy network", path.display()),
                format!(
                    "{} inputs and {} outputs for {}",
                    env.state_dim(),
                    env.n_actions(),
                    fixture.env
                ),
                format!(
                    "{} and {}",
                    fixture.policy.net.inputs(),
                    fixture.policy.net.outputs()
                ),
            ));
        }
        Ok(fixture)
    }

    /// The fixture of `role` of `env` in the fixture directory `dir`:
    /// `dir/<env>/<role>.json`, checked to be that environment's and that role's.
    ///
    /// # Errors
    /// As [`load`](Self::load), or if the file holds another environment's or role's
    /// policy.
    pub fn load_role(dir: &std::path::Path, env: EnvId, role: Role) -> Result<Self> {
        let path = dir.join(env.name()).join(format!("{role}.json"));
        let fixture = Self::load(&path)?;
        if (fixture.env, fixture.role) != (env, role) {
            return Err(Error::input(
                path.display().to_string(),
                format!(
                    "holds {}'s {} policy, expected {env}'s {role}",
                    fixture.env, fixture.role
                ),
            ));
        }
        Ok(fixture)
    }
}
