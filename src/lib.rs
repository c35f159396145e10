//! `ssw`: offline policy evaluation with soft stability weighting.
//!
//! This crate implements, from scratch, Park et al., "Offline evaluation in RL: soft
//! stability weighting to combine fitted Q-learning and model-based methods" (NeurIPS 2022
//! Offline RL Workshop): ensembles of fitted Q evaluation (FQE) and model-based evaluation
//! (MBE), combined per state-action by soft stability weighting (SSW) and its
//! partial-rollout variant (SSWPR).
//!
//! Layers, lowest first (a layer never imports a higher one):
//! - [`nn`]: reverse-mode autodiff on faer matrices, MLPs, initialization, Adam.
//! - [`artifact`]: atomic writes and JSON documents on disk.
//! - [`env`](mod@env): 2DWorld and Mountain Car (SPEC 2), and users' own tasks from a JSON spec.
//! - [`policy`]: policies, lockstep rollouts, Monte Carlo values, DQN training.
//! - [`data`]: logged data sets, their on-disk formats (CSV, JSON lines), their checks
//!   against a task, and summaries.
//! - [`ope`]: the estimators, FQE and model-based, as seeded ensembles.
//! - `experiment` (feature `json`): the paper's protocol per environment, its report,
//!   tables and figures.
//! - `evaluate` (feature `json`): a policy's value from a user's own log.
//! - [`combine`]: the SSW and SSWPR combiners, on plain matrices of ensemble predictions
//!   (independent of [`nn`]: it works on any estimator's outputs).
//!
//! The lean library builds with `default-features = false`; the `cli` feature adds the
//! command-line tool and `json` the JSON helpers.

pub mod artifact;
pub mod combine;
pub mod data;
pub mod env;
pub mod error;
#[cfg(feature = "json")]
pub mod evaluate;
#[cfg(feature = "json")]
pub mod experiment;
pub mod nn;
pub mod ope;
pub mod policy;
pub mod seed;

pub use error::{Error, Result};

/// The floating-point type of every numeric computation in the crate.
///
/// Kept in one place so that gradient checks (which need `f64`) and the training code
/// always agree.
pub type Scalar = f64;
