//! An evaluation's options by the command line's names (`members`, `fqe_steps`,
//! `perturbation`, ...) and with its defaults, read from a JSON object: what a front end
//! other than the CLI (the Python binding's keyword arguments) gives, so that every front
//! end maps the same names onto the same settings. Choices are the CLI's words, with `-`
//! or `_` alike (`termination-aware` or `termination_aware`); an unknown name is an error
//! listing the known ones.

use serde::Deserialize;

use super::EvaluateConfig;
use super::config::{
    DEFAULT_INTERVAL_LEVEL, DEFAULT_MODEL_CHECK_TRANSITIONS, DEFAULT_VALUE_STATES,
};
use crate::estimate::Method;
use crate::nn::Precision;
use crate::ope::{
    FqeConfig, FqeFloor, FqeTime, KeepRule, MbeConfig, Perturbation, RewardModel, Termination,
};
use crate::policy::behavior::BehaviorSource;
use crate::{Error, Result, Scalar};

/// The options (see the [module documentation](self)); `Default` is the CLI's defaults.
#[derive(Clone, Debug, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EvaluateOptions {
    /// `--members`.
    pub members: usize,
    /// `--seed`.
    pub seed: u64,
    /// `--fqe-steps`.
    pub fqe_steps: usize,
    /// `--fqe-tol`.
    pub fqe_tol: Scalar,
    /// `--fqe-keep`, as the CLI spells it (`relative_within:1.15`).
    pub fqe_keep: String,
    /// `--fqe-floor` (`horizon` or `off`).
    pub fqe_floor: String,
    /// `--fqe-time` (`auto`, `on` or `off`).
    pub fqe_time: String,
    /// `--behavior`.
    pub behavior: BehaviorSource,
    /// `--is-clip`.
    pub is_clip: Option<Scalar>,
    /// `--mbe-steps`.
    pub mbe_steps: usize,
    /// `--reference`.
    pub reference: usize,
    /// `--k`.
    pub k: usize,
    /// `--reward-model`.
    pub reward_model: RewardModel,
    /// `--termination`.
    pub termination: Option<Termination>,
    /// `--bvft-transitions`.
    pub bvft_transitions: usize,
    /// `--perturbation`.
    pub perturbation: Perturbation,
    /// `--value-states`.
    pub value_states: usize,
    /// `--model-check-transitions`.
    pub model_check_transitions: usize,
    /// `--precision`.
    pub precision: Precision,
    /// `--action-samples`.
    pub action_samples: Option<usize>,
    /// `--interval-level`.
    pub interval_level: Scalar,
    /// `--top-k`.
    pub top_k: usize,
    /// `--pick-method`, by its name (`OPERA`, `SSW`, ...).
    pub pick_method: Option<String>,
    /// `--policy-timeout`, seconds.
    pub policy_timeout: Scalar,
    /// `--clamp-states`.
    pub clamp_states: bool,
    /// `--clamp-actions`.
    pub clamp_actions: bool,
    /// `--threads`.
    pub threads: Option<usize>,
    /// `--force`.
    pub force: bool,
}

impl Default for EvaluateOptions {
    fn default() -> Self {
        EvaluateOptions {
            members: 5,
            seed: 0,
            fqe_steps: 75_000,
            fqe_tol: 0.001,
            fqe_keep: "relative_within:1.15".into(),
            fqe_floor: "horizon".into(),
            fqe_time: "auto".into(),
            behavior: BehaviorSource::Estimate,
            is_clip: None,
            mbe_steps: 50_000,
            reference: 1000,
            k: 5,
            reward_model: RewardModel::TerminationAware,
            termination: None,
            bvft_transitions: 500,
            perturbation: Perturbation::Init,
            value_states: DEFAULT_VALUE_STATES,
            model_check_transitions: DEFAULT_MODEL_CHECK_TRANSITIONS,
            precision: Precision::F64,
            action_samples: None,
            interval_level: DEFAULT_INTERVAL_LEVEL,
            top_k: 3,
            pick_method: None,
            policy_timeout: 30.0,
            clamp_states: false,
            clamp_actions: false,
            threads: None,
            force: false,
        }
    }
}

/// The options whose values are choices (written with `-` by the CLI, `_` by serde).
const CHOICES: [&str; 5] = [
    "behavior",
    "reward_model",
    "termination",
    "perturbation",
    "precision",
];

impl EvaluateOptions {
    /// The options of a JSON object (absent ones at their defaults).
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] naming an unknown option or a value of the wrong kind.
    pub fn from_json(text: &str) -> Result<Self> {
        let mut value: serde_json::Value = serde_json::from_str(text)
            .map_err(|e| Error::config("options", format!("not a JSON object: {e}")))?;
        let Some(map) = value.as_object_mut() else {
            return Err(Error::config("options", "not a JSON object"));
        };
        for key in CHOICES {
            if let Some(serde_json::Value::String(s)) = map.get_mut(key) {
                *s = s.replace('-', "_");
            }
        }
        serde_json::from_value(value).map_err(|e| Error::config("options", e.to_string()))
    }

    /// The evaluation's settings, as the CLI maps the same options.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] for a keep rule or floor the CLI would refuse.
    pub fn config(&self) -> Result<EvaluateConfig> {
        Ok(EvaluateConfig {
            members: self.members,
            seed: self.seed,
            fqe: FqeConfig {
                max_steps: self.fqe_steps,
                tol: self.fqe_tol,
                keep: self.fqe_keep.parse::<KeepRule>()?,
                ..FqeConfig::default()
            },
            mbe: MbeConfig {
                max_steps: self.mbe_steps,
                reward_model: self.reward_model,
                ..MbeConfig::default()
            },
            k: self.k,
            reference: self.reference,
            precision: self.precision,
            termination: self.termination,
            bvft_transitions: self.bvft_transitions,
            perturbation: self.perturbation,
            value_states: self.value_states,
            action_samples: self.action_samples,
            interval_level: self.interval_level,
            model_check_transitions: self.model_check_transitions,
            fqe_floor: self.fqe_floor.parse::<FqeFloor>()?,
            fqe_time: self.fqe_time.parse::<FqeTime>()?,
            behavior: self.behavior,
            importance_clip: self.is_clip,
            ..EvaluateConfig::default()
        })
    }

    /// The method picks are by, if one is named.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] naming `pick_method` for an unknown method.
    pub fn pick(&self) -> Result<Option<Method>> {
        self.pick_method
            .as_deref()
            .map(|m| {
                m.parse::<Method>()
                    .map_err(|e| Error::config("pick_method", e.to_string()))
            })
            .transpose()
    }
}
