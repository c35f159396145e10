//! An evaluation's settings ([`EvaluateConfig`]), their defaults and their check.

use serde::{Deserialize, Serialize};

use crate::checked::Checked;
use crate::nn::Precision;
use crate::ope::{FqeConfig, FqeFloor, FqeTime, MbeConfig, Perturbation, Termination};
use crate::policy::behavior::BehaviorSource;
use crate::{Error, Result, Scalar};

/// Settings of an evaluation; `Default` is the paper's (docs/method.md §6-10) with 5 members.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvaluateConfig {
    /// Members per ensemble.
    pub members: usize,
    /// Master seed.
    pub seed: u64,
    /// FQE settings (its `gamma` is replaced by the task's).
    pub fqe: FqeConfig,
    /// Model-based settings.
    pub mbe: MbeConfig,
    /// Share of episodes held out for FQE's TD checks (the last ones).
    pub fqe_val_fraction: Scalar,
    /// Size of SSW's reference set.
    pub reference: usize,
    /// SSW's quantile level.
    pub c: Scalar,
    /// SSWPR's horizon.
    pub k: usize,
    /// The precision the estimators' networks train and predict in (recorded when not
    /// the default `f64`).
    #[serde(default, skip_serializing_if = "Precision::is_default")]
    pub precision: Precision,
    /// How model rollouts end besides the horizon (docs/method.md §7a); `None` chooses:
    /// the spec's declared rule if it has one, else a rule learned from the log's
    /// terminations if it has any, else none. The evaluation records the choice.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub termination: Option<Termination>,
    /// Logged transitions BVFT scores its candidates on (a seeded subsample; 0 leaves
    /// BVFT out). Each costs every model-based member a rollout from it and from its
    /// next state under each action the policy can take there.
    #[serde(default = "default_bvft_transitions")]
    pub bvft_transitions: usize,
    /// What makes ensemble members differ (docs/method.md §8); with `bootstrap` each
    /// member fits one resample of the log's episodes and OPERA runs (§15).
    #[serde(default, skip_serializing_if = "Perturbation::is_init")]
    pub perturbation: Perturbation,
    /// The most initial states the policy's value is computed over (docs/method.md §14):
    /// a log with more episodes has its value computed, by every method, over a seeded
    /// subsample of this many of them; FQE's value over all of them is reported beside
    /// it ([`Evaluation::value_states`](super::Evaluation::value_states)). Each costs every model-based member rollouts
    /// from it and from its first `k` rollout states.
    #[serde(
        default = "default_value_states",
        skip_serializing_if = "is_default_value_states"
    )]
    pub value_states: usize,
    /// For a box of actions and a stochastic policy: the draws of the policy's action
    /// per state that stand for its distribution (FQE's targets, the initial-state
    /// queries, BVFT's next states); `None` is [`DEFAULT_ACTION_SAMPLES`]. A
    /// deterministic policy takes one. Recorded (as used) only for a box.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub action_samples: Option<usize>,
    /// The two-sided level of the value's intervals (docs/method.md §18), computed under
    /// `perturbation` bootstrap; recorded when not the default 0.9.
    #[serde(
        default = "default_interval_level",
        skip_serializing_if = "is_default_interval_level"
    )]
    pub interval_level: Scalar,
    /// The most held-out transitions the model-based nets' early-stopping checks read: a
    /// model validation split holding more is checked on a seeded subsample of its
    /// episodes this large (docs/method.md §14), recorded in [`Evaluation::model_checks`](super::Evaluation::model_checks).
    /// Each check is a forward pass over them every `mbe.check_every` steps, so on a
    /// long log the checks cost more than the training, and past some thousands of
    /// transitions their verdict does not sharpen. FQE's TD checks read their whole split.
    #[serde(
        default = "default_model_check_transitions",
        skip_serializing_if = "is_default_model_check_transitions"
    )]
    pub model_check_transitions: usize,
    /// FQE's propagation floor when `fqe.min_steps` is 0 (docs/method.md §14.23):
    /// [`FqeFloor::Horizon`] by default; a configuration written without the field
    /// reads as [`FqeFloor::Off`], the rule it was run with.
    #[serde(default = "FqeFloor::off", skip_serializing_if = "FqeFloor::is_off")]
    pub fqe_floor: FqeFloor,
    /// Whether FQE reads the step where the task's state does not count steps
    /// (docs/method.md §14.24): [`FqeTime::Auto`] by default; a configuration written
    /// without the field reads as [`FqeTime::Off`], the rule it was run with.
    #[serde(default = "FqeTime::off", skip_serializing_if = "FqeTime::is_off")]
    pub fqe_time: FqeTime,
    /// Where the importance-sampling family's behavior propensities come from when the
    /// log has none (docs/method.md §20): [`BehaviorSource::Estimate`] by default; a
    /// configuration written without the field reads as [`BehaviorSource::LogOnly`].
    #[serde(
        default = "BehaviorSource::log_only",
        skip_serializing_if = "BehaviorSource::is_log_only"
    )]
    pub behavior: BehaviorSource,
    /// The largest per-step importance ratio the family uses: ratios above it are
    /// clipped to it (docs/method.md §20), trading bias for variance; `None` clips none.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub importance_clip: Option<Scalar>,
}

/// Queries per lockstep batch of `evaluate`'s model rollouts ([`RolloutRequest::chunk`]):
/// a request of more (the first `k` rollout states of every other member, 20,000 of them
/// per member for 1000 initial states) rolls out in equal chunks side by side, so that
/// every core is busy however few members there are. Requests this small or smaller (the
/// README's example, whose results it leaves as they were) roll out in one batch.
///
/// [`RolloutRequest::chunk`]: crate::ope::RolloutRequest::chunk
pub const EVALUATE_ROLLOUT_CHUNK: usize = 4096;

/// The default of [`EvaluateConfig::model_check_transitions`].
pub const DEFAULT_MODEL_CHECK_TRANSITIONS: usize = 10_000;

fn default_model_check_transitions() -> usize {
    DEFAULT_MODEL_CHECK_TRANSITIONS
}

fn is_default_model_check_transitions(n: &usize) -> bool {
    *n == DEFAULT_MODEL_CHECK_TRANSITIONS
}

/// The default of [`EvaluateConfig::interval_level`]: a nominal 90% interval.
pub const DEFAULT_INTERVAL_LEVEL: Scalar = 0.9;

fn default_interval_level() -> Scalar {
    DEFAULT_INTERVAL_LEVEL
}

fn is_default_interval_level(level: &Scalar) -> bool {
    *level == DEFAULT_INTERVAL_LEVEL
}

/// The default of [`EvaluateConfig::action_samples`]: one draw per state. FQE's targets
/// and the value stay unbiased with one (each transition and initial state has its own
/// draw, and the fits and the value average over them); more draws lower their variance
/// at the cost of one more network evaluation (and policy call) per draw.
pub const DEFAULT_ACTION_SAMPLES: usize = 1;

fn default_bvft_transitions() -> usize {
    500
}

/// The default of [`EvaluateConfig::value_states`].
pub const DEFAULT_VALUE_STATES: usize = 1000;

fn default_value_states() -> usize {
    DEFAULT_VALUE_STATES
}

fn is_default_value_states(n: &usize) -> bool {
    *n == DEFAULT_VALUE_STATES
}

impl Default for EvaluateConfig {
    fn default() -> Self {
        EvaluateConfig {
            members: 5,
            seed: 0,
            fqe: FqeConfig::default(),
            mbe: MbeConfig::default(),
            fqe_val_fraction: 0.1,
            reference: 1000,
            c: 0.2,
            k: 5,
            precision: Precision::F64,
            termination: None,
            bvft_transitions: default_bvft_transitions(),
            perturbation: Perturbation::Init,
            value_states: DEFAULT_VALUE_STATES,
            action_samples: None,
            interval_level: DEFAULT_INTERVAL_LEVEL,
            model_check_transitions: DEFAULT_MODEL_CHECK_TRANSITIONS,
            fqe_floor: FqeFloor::default(),
            fqe_time: FqeTime::default(),
            behavior: BehaviorSource::default(),
            importance_clip: None,
        }
    }
}

impl EvaluateConfig {
    /// Validates every field; [`evaluate`](super::evaluate()) takes the result.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] naming the first field out of range.
    pub fn check(&self) -> Result<Checked<EvaluateConfig>> {
        self.fqe.check()?;
        self.mbe.check()?;
        if self.members < 2 {
            return Err(Error::config(
                "members",
                "an ensemble needs at least 2 members",
            ));
        }
        if !(self.fqe_val_fraction > 0.0 && self.fqe_val_fraction < 1.0) {
            return Err(Error::config("fqe_val_fraction", "must lie in (0, 1)"));
        }
        if self.reference == 0 {
            return Err(Error::config("reference", "must be at least 1"));
        }
        if !(self.c > 0.0 && self.c < 0.5) {
            return Err(Error::config("c", "must lie in (0, 0.5)"));
        }
        if self.k == 0 {
            return Err(Error::config("k", "must be at least 1"));
        }
        if self.value_states == 0 {
            return Err(Error::config("value_states", "must be at least 1"));
        }
        if self.action_samples == Some(0) {
            return Err(Error::config("action_samples", "must be at least 1"));
        }
        if !(self.interval_level > 0.0 && self.interval_level < 1.0) {
            return Err(Error::config("interval_level", "must lie in (0, 1)"));
        }
        if self.model_check_transitions == 0 {
            return Err(Error::config(
                "model_check_transitions",
                "must be at least 1",
            ));
        }
        if let Some(c) = self.importance_clip
            && !(c.is_finite() && c > 0.0)
        {
            return Err(Error::config(
                "importance_clip",
                format!("must be a finite ratio above 0, got {c}"),
            ));
        }
        Ok(Checked::after_check(self.clone()))
    }
}
