//! The paper's experiment (SPEC 11, 12): configuration presets and the per-environment
//! pipeline from committed policies to per-pair errors. Needs the `json` feature (its
//! artifacts are JSON documents).

pub mod artifacts;
pub mod combination;
pub mod config;
pub mod figures;
pub mod model_rollouts;
pub mod pipeline;
pub mod queries;
pub mod report;

pub use config::{ExperimentConfig, Preset};
pub use pipeline::{Ablation, EnvRun, PairErrors, PairResult, Progress, Silent, run_env};
