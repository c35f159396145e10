//! What importance sampling asks of a candidate: the log-probability (discrete actions)
//! or log-density (a box) of each logged action at its state, or why the policy has
//! none. Every policy form answers with an [`ActionDensity`].

use crate::Scalar;

/// A policy's log-probabilities or log-densities of given actions, or why it has none.
#[derive(Clone, Debug, PartialEq)]
pub enum ActionDensity {
    /// One value per row: `ln pi(a | s)` (`-inf` where the policy never takes the action).
    Values(Vec<Scalar>),
    /// Why the policy has no probability or density at these actions.
    Unavailable(String),
}
