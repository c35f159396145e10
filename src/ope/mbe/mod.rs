//! Model-based evaluation (docs/method.md §7): learned transition and reward models,
//! rolled out under the evaluation policy.
//!
//! Every net reads `(scaled state, one-hot action)` through `3 x 200` ReLU layers
//! ([`nets`]). The transition net ([`transition`]) predicts the change of the physical
//! features (all but the time step) in scaled units, each divided by its standard
//! deviation over the training data (a deviation, docs/method.md §14: the raw scaled
//! changes are about 0.01-0.04 on 2DWorld, below the output noise of a net trained with
//! Adam at lr 5e-4). The time step advances by exactly one and termination is the task's
//! own rule (known structure, not learned), or, where the task declares none, a
//! classifier each member learns from the log's terminations ([`termination`]). The reward model ([`reward`]) is
//! termination-aware by default, or the paper's literal `(s, a)` net. Each net trains
//! with Adam (lr 5e-4, batch 32) for at most 50000 steps, checks its validation loss every
//! 1000 steps, stops after 7 checks without improvement and keeps its best weights.
//!
//! `Q_MB(s, a)` rolls the model out from `s` with `a`, then the policy, all queries in
//! one lockstep batch ([`rollout`]): predicted physical features are clamped to the
//! task's bounds and predicted rewards to their model's range, and the discounted rewards
//! are summed until the predicted state is terminal (or, for a task without a time
//! feature, for at most `horizon` steps).

pub mod config;
pub mod member;
pub mod nets;
pub mod reward;
pub mod rollout;
pub mod termination;
pub mod transition;

pub use config::{MbeConfig, RewardModel, mbe_split};
pub use member::{
    MbeMember, MemberFit, ModelStreams, fit, fit_member_reward, fit_member_termination,
    fit_member_transition,
};
pub use nets::NetRecord;
pub use reward::{RewardFit, RewardNet, RewardNets, reward_split};
pub use rollout::{ModelPath, ModelRollouts, RolloutDiagnostics, RolloutRequest, shared_rollouts};
pub use termination::{
    LearnedTermination, RolloutEnds, Termination, TerminationNet, TerminationRecord,
    fit_termination, logged_termination,
};
pub use transition::TransitionModel;
