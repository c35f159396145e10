//! The two estimators SSW combines, as seeded ensembles: fitted Q evaluation
//! ([`fqe`], docs/method.md §6) with its stopping rule ([`stopping`]), and ensembles of them
//! ([`ensemble`], docs/method.md §8), and model-based evaluation ([`mbe`], docs/method.md §7).

pub mod ensemble;
pub mod fqe;
pub mod mbe;
pub mod stopping;

pub use ensemble::{
    FqeEnsemble, MbeEnsemble, MbePredictions, Perturbation, fqe_split, member_identity,
};
pub use fqe::{FqeConfig, FqeData, FqeMember};
pub use mbe::{
    MbeConfig, MbeMember, ModelPath, ModelRollouts, RewardModel, RolloutDiagnostics,
    RolloutRequest, mbe_split,
};
pub use stopping::{Decision, StopReason, StopRule, StoppingRule};
