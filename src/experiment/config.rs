//! The experiment's configuration (docs/method.md §11, §12): every number of the protocol
//! is a field.

use serde::{Deserialize, Serialize};

use crate::checked::Checked;
use crate::env::EnvId;
use crate::nn::Precision;
use crate::ope::{FqeConfig, KeepRule, MbeConfig, Perturbation, RewardModel};
use crate::{Error, Result, Scalar};

/// Which scale to run at.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum Preset {
    /// The paper's protocol.
    #[cfg_attr(
        feature = "cli",
        value(help = "the paper's protocol (about half an hour on 2 cores)")
    )]
    Full,
    /// The same pipeline scaled down for a smoke run of a couple of minutes.
    #[cfg_attr(
        feature = "cli",
        value(help = "the same pipeline scaled down: a few minutes")
    )]
    Quick,
    /// Seconds: what the tests run.
    #[cfg_attr(feature = "cli", value(help = "seconds: what the tests run"))]
    Tiny,
}

/// Everything one environment's run depends on.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ExperimentConfig {
    /// The preset these values came from.
    pub preset: Preset,
    /// Logged episodes per behavior policy (docs/method.md §5).
    pub episodes: usize,
    /// Trailing episodes held out for FQE's TD checks.
    pub fqe_val_episodes: usize,
    /// Members per ensemble (docs/method.md §8).
    pub members: usize,
    /// FQE settings (docs/method.md §6).
    pub fqe: FqeConfig,
    /// Model-based settings (docs/method.md §7).
    pub mbe: MbeConfig,
    /// Episodes of the evaluation policy the tuples are drawn from (docs/method.md §11).
    pub tuple_episodes: usize,
    /// Evaluation tuples per pair.
    pub tuples: usize,
    /// Size of SSW's reference set (docs/method.md §9).
    pub reference: usize,
    /// Rollouts averaged for ground truth when the evaluation policy is stochastic.
    pub truth_repeats: usize,
    /// SSW's quantile level.
    pub c: Scalar,
    /// Discount.
    pub gamma: Scalar,
    /// SSWPR's horizon `k` (docs/method.md §10).
    pub sswpr_k: usize,
    /// Quantile levels of the `c` ablation (Table 8), beside the main `c`.
    pub ablation_c: Vec<Scalar>,
    /// SSWPR horizons of the `k` ablation, beside the main `k`.
    pub ablation_k: Vec<usize>,
    /// Also fit FQE without its stopping rule and recompute everything downstream.
    pub ablation_fqe_no_rule: bool,
    /// Reward models reported beside the main one (`mbe.reward_model`), each with its own
    /// model-based predictions and combinations on the same transition nets and FQE
    /// members (docs/method.md §7).
    pub ablation_reward_models: Vec<RewardModel>,
    /// Also learn each model-based member's termination from the logged data (instead of
    /// the environment's known rule) and report the run with it as an ablation row
    /// (docs/method.md §7a).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub ablation_learned_termination: bool,
    /// What makes ensemble members differ (docs/method.md §8): the paper's random
    /// initialization alone, or also a bootstrap resample of the training episodes.
    #[serde(default, skip_serializing_if = "Perturbation::is_init")]
    pub perturbation: Perturbation,
    /// Logged transitions in each of BVFT's two seeded subsamples per pair
    /// (docs/method.md §16): the candidates are scored on the first, the second tells how
    /// stable the selection is. 0 runs no BVFT (and is what a `results.json` from before
    /// BVFT reads as).
    #[serde(default)]
    pub bvft_transitions: usize,
    /// The precision the estimators' networks train and predict in (docs/method.md §3);
    /// recorded in the configuration (and so in `results.json`) when it is not the
    /// default.
    #[serde(default, skip_serializing_if = "Precision::is_default")]
    pub precision: Precision,
}

impl ExperimentConfig {
    /// This configuration with FQE members keeping `keep`'s network (with any rule but
    /// the default, the report adds FQE keeping its lowest-TD network as an ablation).
    pub fn with_fqe_keep(mut self, keep: KeepRule) -> Self {
        self.fqe.keep = keep;
        self
    }

    /// This configuration with ensembles perturbed by `perturbation`, their networks in
    /// `precision`.
    pub fn with_ensembles(mut self, perturbation: Perturbation, precision: Precision) -> Self {
        self.perturbation = perturbation;
        self.precision = precision;
        self
    }

    /// The configuration of `preset` for `env` (FQE's tolerance is per environment).
    pub fn new(preset: Preset, env: EnvId) -> Self {
        let tol = match env {
            EnvId::TwoDWorld => 0.001,
            EnvId::MountainCar => 0.00025,
        };
        let full = ExperimentConfig {
            preset,
            episodes: 1000,
            fqe_val_episodes: 20,
            members: 5,
            fqe: FqeConfig {
                tol,
                ..FqeConfig::default()
            },
            mbe: MbeConfig::default(),
            tuple_episodes: 100,
            tuples: 500,
            reference: 1000,
            truth_repeats: 100,
            c: 0.2,
            gamma: 0.99,
            sswpr_k: 5,
            ablation_c: vec![0.15, 0.25],
            ablation_k: vec![3, 7],
            ablation_fqe_no_rule: true,
            ablation_reward_models: vec![RewardModel::StateAction],
            ablation_learned_termination: true,
            perturbation: Perturbation::Init,
            bvft_transitions: 500,
            precision: Precision::F64,
        };
        match preset {
            Preset::Full => full,
            Preset::Quick => ExperimentConfig {
                episodes: 200,
                members: 3,
                fqe: FqeConfig {
                    max_steps: 15_000,
                    ..full.fqe
                },
                mbe: MbeConfig {
                    max_steps: 8000,
                    ..full.mbe
                },
                tuple_episodes: 30,
                tuples: 200,
                reference: 300,
                truth_repeats: 20,
                bvft_transitions: 200,
                ..full
            },
            Preset::Tiny => ExperimentConfig {
                episodes: 30,
                fqe_val_episodes: 5,
                members: 2,
                fqe: FqeConfig {
                    max_steps: 600,
                    check_every: 50,
                    ..full.fqe
                },
                mbe: MbeConfig {
                    max_steps: 300,
                    check_every: 100,
                    val_fraction: 0.2,
                    ..full.mbe
                },
                tuple_episodes: 5,
                tuples: 10,
                reference: 15,
                truth_repeats: 3,
                bvft_transitions: 10,
                ..full
            },
        }
    }

    /// Every reward model the run fits: the main one first, then the others reported
    /// beside it (without repeats).
    pub fn reward_models(&self) -> Vec<RewardModel> {
        let mut models = vec![self.mbe.reward_model];
        for &m in &self.ablation_reward_models {
            if !models.contains(&m) {
                models.push(m);
            }
        }
        models
    }

    /// The longest SSWPR horizon any estimate needs: one set of partial rollouts of this
    /// length serves every horizon.
    pub fn k_max(&self) -> usize {
        self.ablation_k
            .iter()
            .copied()
            .fold(self.sswpr_k, usize::max)
    }

    /// Validates every field; [`super::run_env`] takes the result.
    ///
    /// # Errors
    /// [`crate::Error::InvalidConfig`] naming the first field out of range.
    pub fn check(&self) -> Result<Checked<ExperimentConfig>> {
        self.fqe.check()?;
        self.mbe.check()?;
        for (name, v) in [
            ("episodes", self.episodes),
            ("tuple_episodes", self.tuple_episodes),
            ("tuples", self.tuples),
            ("reference", self.reference),
            ("truth_repeats", self.truth_repeats),
        ] {
            if v == 0 {
                return Err(Error::config(name, "must be at least 1"));
            }
        }
        if self.members < 2 {
            return Err(Error::config(
                "members",
                "an ensemble needs at least 2 members",
            ));
        }
        if self.fqe_val_episodes == 0 || self.fqe_val_episodes >= self.episodes {
            return Err(Error::config(
                "fqe_val_episodes",
                "must be at least 1 and fewer than the episodes",
            ));
        }
        for (i, &c) in std::iter::once(&self.c).chain(&self.ablation_c).enumerate() {
            if !(c > 0.0 && c < 0.5) {
                let name = if i == 0 { "c" } else { "ablation_c" };
                return Err(Error::config(
                    name,
                    format!("must lie in (0, 0.5), got {c}"),
                ));
            }
        }
        if self.sswpr_k == 0 || self.ablation_k.contains(&0) {
            return Err(Error::config(
                "sswpr_k",
                "SSWPR horizons must be at least 1",
            ));
        }
        if !(self.gamma > 0.0 && self.gamma <= 1.0) {
            return Err(Error::config("gamma", "must lie in (0, 1]"));
        }
        Ok(Checked::after_check(self.clone()))
    }
}
