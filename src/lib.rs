//! `ssw`: offline policy evaluation with soft stability weighting.
//!
//! This crate implements, from scratch, Park et al., "Offline evaluation in RL: soft
//! stability weighting to combine fitted Q-learning and model-based methods" (NeurIPS 2022
//! Offline RL Workshop): ensembles of fitted Q evaluation (FQE) and model-based evaluation
//! (MBE), combined per state-action by soft stability weighting (SSW) and its
//! partial-rollout variant (SSWPR). The method, every choice the paper leaves open and
//! every deviation from it are written down in the repository's `docs/method.md`; the
//! code cites its sections as `docs/method.md §n`.
//!
//! Layers, lowest first (a layer never imports a higher one):
//! - [`states`], [`predictions`], [`scaling`], [`seed`], [`parallel`], [`progress`],
//!   [`artifact`], [`checked`], [`error`]: the shared vocabulary (state batches, `members x
//!   queries` prediction matrices, the bounds-to-`[-1, 1]` map, seed streams, parallel
//!   maps, progress hooks, atomic files, checked configurations, errors).
//! - [`nn`]: reverse-mode autodiff on faer matrices, MLPs, initialization, Adam, gradient
//!   checks.
//! - [`env`](mod@env): 2DWorld and Mountain Car (§2), and users' own tasks from a JSON spec.
//! - [`policy`]: policies, lockstep rollouts, Monte Carlo values, DQN training.
//! - [`data`]: logged data sets, their on-disk formats and checks, and users' policy and
//!   query files.
//! - [`ope`]: the estimators, FQE and model-based, as seeded ensembles.
//! - [`combine`]: SSW, SSWPR and AVG on plain prediction matrices (independent of [`nn`]:
//!   it works on any estimator's outputs).
//! - [`estimate`]: from fitted ensembles to prediction sets and every estimate (FQE, MB,
//!   AVG, SSW, SSWPR) on any query sets.
//! - `experiment` (feature `json`): the paper's protocol, its analysis, report and figures.
//! - `evaluate` (feature `json`): a policy's value from a user's own log.
//!
//! `experiment` and `evaluate` both build on [`estimate`] and never import each other.
//! The lean library builds with `default-features = false` (faer, rand, serde only); the
//! `parallel` feature adds rayon, `json` the JSON formats and `cli` the command-line tool.
//!
//! # Example
//!
//! Step an environment, train a small network with the tape, check its gradient, and
//! combine two methods' ensemble predictions by SSW, all without the CLI:
//!
//! ```
//! use faer::Mat;
//! use ssw::combine::{MethodPredictions, SswConfig, combine};
//! use ssw::env::EnvId;
//! use ssw::nn::{AdamConfig, GradCheck, NetSpec, Network, Trainer};
//!
//! // Mountain Car: reset, then push right once.
//! let env = EnvId::MountainCar.env();
//! let mut rng = ssw::seed::stream(0, "example/env");
//! let (mut s, mut next) = ([0.0; 3], [0.0; 3]);
//! env.reset(&mut rng, &mut s);
//! let (reward, done) = env.step(&s, 2, &mut next);
//! assert_eq!((reward, done, next[2]), (-1.0, false, 1.0));
//!
//! // Fit y = 2x - 1 with a 1 -> 16 -> 1 ReLU network and Adam.
//! let mut net = Network::init(NetSpec::plain(1, &[16], 1), &mut ssw::seed::stream(0, "example/net"))?;
//! let x = Mat::from_fn(32, 1, |i, _| i as f64 / 16.0 - 1.0);
//! let y = Mat::from_fn(32, 1, |i, _| 2.0 * x[(i, 0)] - 1.0);
//! let mut trainer = Trainer::new(&net, &AdamConfig::with_lr(1e-2).check()?);
//! let first = trainer.regression_step(&mut net, x.as_ref(), y.as_ref())?;
//! let mut last = first;
//! for _ in 0..300 {
//!     last = trainer.regression_step(&mut net, x.as_ref(), y.as_ref())?;
//! }
//! assert!(last < 0.05 * first, "loss {first} -> {last}");
//!
//! // The tape's gradient of that loss against central differences.
//! let report = GradCheck::default().run(net.params(), None, |rec| {
//!     let xv = rec.input(x.as_ref());
//!     let out = net.forward(rec, xv);
//!     let t = rec.input(y.as_ref());
//!     rec.mse(out, t)
//! });
//! assert!(report.kink_free() && report.worst_error < 1e-6, "{report:?}");
//!
//! // Two methods, three members each, on a reference set and one query: FQE's members
//! // agree at the query (u = 0), so SSW takes FQE's median.
//! let fqe = MethodPredictions::from_rows(
//!     "fqe",
//!     &[vec![1.0, 2.0, 3.0], vec![0.0, 2.0, 4.0], vec![1.5, 2.0, 2.5]],
//!     &[vec![5.0, 5.0, 5.0]],
//! )?;
//! let mb = MethodPredictions::from_rows(
//!     "mb",
//!     &[vec![1.0, 2.0, 3.0], vec![0.0, 2.0, 4.0], vec![1.5, 2.0, 2.5]],
//!     &[vec![3.0, 7.0, 8.0]],
//! )?;
//! let ssw = combine(&[fqe, mb], &SswConfig::default().check()?)?;
//! assert_eq!(ssw.estimate, vec![5.0]);
//! # Ok::<(), ssw::Error>(())
//! ```

#![deny(missing_docs)]

pub mod artifact;
pub mod checked;
pub mod combine;
pub mod data;
pub mod env;
pub mod error;
pub mod estimate;
#[cfg(feature = "json")]
pub mod evaluate;
#[cfg(feature = "json")]
pub mod experiment;
pub mod nn;
pub mod ope;
pub mod parallel;
pub mod policy;
pub mod predictions;
pub mod progress;
#[cfg(feature = "bars")]
pub mod progress_bars;
pub mod scaling;
pub mod seed;
pub mod sha256;
pub mod states;
#[cfg(feature = "json")]
mod svg;

pub use error::{Error, Result};

/// The floating-point type of everything outside the estimators' networks: data,
/// policies, environments, ground truth, TD and validation errors, every prediction an
/// estimator hands out, the combinations and the reports.
///
/// The networks of FQE and of the model-based method train and predict in the run's
/// [`nn::Precision`] (`f32` or `f64`, through [`nn::Float`]); above [`ope`] their
/// ensembles are precision-free ([`nn::InPrecision`]) and answer in `Scalar`. Gradient
/// checks always run in `f64`.
pub type Scalar = f64;
