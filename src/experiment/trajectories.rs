//! The simulations behind the trajectory figure: a few episodes of each of an
//! environment's policies from reset, on the true dynamics.

use std::path::Path;

use crate::Result;
use crate::data::trajectories;
use crate::env::EnvId;
use crate::policy::Role;
use crate::policy::fixtures::PolicyFixture;
use crate::states::States;

/// Episodes of each policy drawn in the trajectories figure.
pub const TRAJECTORY_EPISODES: usize = 5;

/// `(role, episodes)` for every policy in `fixtures/<env>/`: [`TRAJECTORY_EPISODES`]
/// episodes each, from the streams `"figures/<env>/<role>"` under `seed`.
pub fn policy_trajectories(
    env: EnvId,
    fixtures: &Path,
    seed: u64,
) -> Result<Vec<(Role, Vec<States>)>> {
    Role::ALL
        .iter()
        .map(|&role| {
            let f = PolicyFixture::load_role(fixtures, env, role)?;
            let t = trajectories(
                env.env(),
                &f.policy,
                TRAJECTORY_EPISODES,
                seed,
                &format!("figures/{env}/{role}"),
            )?;
            Ok((role, t))
        })
        .collect()
}
