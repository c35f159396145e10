//! The paper's experiment (docs/method.md §11, §12): configuration presets, the
//! per-environment pipeline from committed policies to per-pair estimates, their
//! analysis, the report's tables and its figures. Needs the `json` feature (its
//! artifacts are JSON documents). The estimates themselves come from
//! [`crate::estimate`].

pub mod ablation;
pub mod aggregate;
pub mod analysis;
pub mod artifacts;
pub mod bvft;
pub mod comparison;
pub mod config;
pub mod figures;
pub mod interval;
pub mod merge;
pub mod metrics;
pub mod pair;
pub mod peers;
pub mod pipeline;
pub mod precision;
pub mod queries;
pub mod report;
pub mod report_files;
pub mod results;
pub mod seeds;
pub mod table;
pub mod trajectories;
pub mod variants;

pub use ablation::AblationKind;
pub use config::{ExperimentConfig, Preset};
pub use pair::{Ablation, MethodEstimates, PairDiagnostics, PairResult, PolicyValues, TupleTruth};
pub use pipeline::run_env;
pub use results::{DataSummaryRecord, EnvRun, SeedRuns};
