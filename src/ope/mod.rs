//! The two estimators SSW combines, as seeded ensembles: fitted Q evaluation
//! ([`fqe`], docs/method.md §6) with its stopping rule ([`stopping`]), and ensembles of them
//! ([`ensemble`], docs/method.md §8), and model-based evaluation ([`mbe`], docs/method.md §7).
//! Beside them, the importance-sampling family ([`importance`], docs/method.md §19), which
//! reads the behavior's probabilities of the logged actions. The networks train in a [`Float`](crate::nn::Float) precision; [`fitted`] holds the
//! same estimators in a precision chosen at run time, for the layers above.

pub mod ensemble;
pub mod fitted;
pub mod fqe;
mod fqe_predict;
pub mod fqe_rules;
pub mod fqe_time;
pub mod importance;
pub mod mbe;
pub mod stopping;

pub use ensemble::{
    FqeEnsemble, FqeFit, MbeEnsemble, MbeFit, MbePredictions, Perturbation, fqe_split,
    member_identity,
};
pub use fitted::{
    FittedFqe, FittedFqeMember, FittedFqeRules, FittedMbe, FittedMbeMember, FittedNet,
    FittedReward, FittedTermination, FittedTransition, FqeFitIn, MemberNet, PreparedFqeData,
};
pub use fqe::{FqeConfig, FqeData, FqeFloor, FqeMember, FqeRule, FqeTime, KeepRule, StepInput};
pub use importance::{DrTerms, IsEstimator, IsLog};
pub use mbe::{
    LearnedTermination, MbeConfig, MbeMember, MemberFit, ModelPath, ModelRollouts, ModelStreams,
    RewardModel, RolloutDiagnostics, RolloutEnds, RolloutRequest, Termination, TerminationRecord,
    logged_termination, mbe_split,
};
pub use stopping::{Decision, StopReason, StopRule, StoppingRule};
