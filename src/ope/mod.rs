//! The two estimators SSW combines, as seeded ensembles: fitted Q evaluation
//! ([`fqe`], SPEC 6) with its stopping rule ([`stopping`]), and ensembles of them
//! ([`ensemble`], SPEC 8).

pub mod ensemble;
pub mod fqe;
pub mod stopping;

pub use ensemble::{FqeEnsemble, fqe_split};
pub use fqe::{FqeConfig, FqeData, FqeMember};
pub use stopping::{Decision, StopReason, StopRule, StoppingRule};
