//! The model-based method's hyperparameters and its training / validation split.

use rand::seq::SliceRandom;
use serde::{Deserialize, Serialize};

use crate::checked::Checked;
use crate::data::{ActionColumn, Dataset};
use crate::nn::AdamConfig;
use crate::seed::stream;
use crate::{Error, Result, Scalar};

/// Model-based hyperparameters (docs/method.md §7).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MbeConfig {
    /// Step budget per net.
    pub max_steps: usize,
    /// Minibatch size.
    pub batch: usize,
    /// Adam learning rate.
    pub lr: Scalar,
    /// Steps between validation checks.
    pub check_every: usize,
    /// Checks without improvement before stopping.
    pub patience: usize,
    /// Share of episodes held out for validation.
    pub val_fraction: Scalar,
    /// How rewards are modelled (docs/method.md §7).
    pub reward_model: RewardModel,
    /// How rollouts end besides the horizon (docs/method.md §7a); left out of saved
    /// configurations when it is the declared rule, the default.
    #[serde(default, skip_serializing_if = "Termination::is_declared")]
    pub termination: Termination,
}

/// How a model-based member predicts rewards.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum RewardModel {
    /// Rewards tied to the termination rule: one net for steps that end the episode (into
    /// the goal, or a logged termination for a learned rule), one for every other step; a
    /// rollout is paid the first net's reward only on a step that ends it (the default).
    #[cfg_attr(
        feature = "cli",
        value(
            help = "one net for steps that end the episode, one for the rest",
            alias = "termination_aware"
        )
    )]
    #[default]
    TerminationAware,
    /// The paper's literal model: one net of `(s, a)` for every step.
    #[cfg_attr(
        feature = "cli",
        value(help = "the paper's single (s, a) net", alias = "state_action")
    )]
    StateAction,
}

impl RewardModel {
    /// Both models, the default first.
    pub const ALL: [RewardModel; 2] = [RewardModel::TerminationAware, RewardModel::StateAction];

    /// The name used in configurations, file names and reports.
    pub fn name(self) -> &'static str {
        match self {
            RewardModel::TerminationAware => "termination_aware",
            RewardModel::StateAction => "state_action",
        }
    }
}

impl std::fmt::Display for RewardModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl Default for MbeConfig {
    fn default() -> Self {
        MbeConfig {
            max_steps: 50_000,
            batch: 32,
            lr: 5e-4,
            check_every: 1000,
            patience: 7,
            val_fraction: 0.1,
            reward_model: RewardModel::TerminationAware,
            termination: Termination::Declared,
        }
    }
}

impl MbeConfig {
    /// Validates every field; fits take the result.
    ///
    /// # Errors
    /// [`Error::InvalidConfig`] naming the first field out of range.
    pub fn check(&self) -> Result<Checked<MbeConfig>> {
        for (name, v) in [
            ("mbe.max_steps", self.max_steps),
            ("mbe.batch", self.batch),
            ("mbe.check_every", self.check_every),
            ("mbe.patience", self.patience),
        ] {
            if v == 0 {
                return Err(Error::config(name, "must be at least 1"));
            }
        }
        if !(self.val_fraction > 0.0 && self.val_fraction < 1.0) {
            return Err(Error::config("mbe.val_fraction", "must lie in (0, 1)"));
        }
        AdamConfig::with_lr(self.lr).check()?;
        Ok(Checked::after_check(self.clone()))
    }
}

/// Splits logged data for model training (docs/method.md §5): a `fraction` of the episodes,
/// chosen by `seed`, is the validation set.
///
/// # Errors
/// If the fraction leaves no training or no validation episode.
pub fn mbe_split<A: ActionColumn>(
    data: &Dataset<A>,
    fraction: Scalar,
    seed: u64,
) -> Result<(Dataset<A>, Dataset<A>)> {
    let mut ids: Vec<usize> = data.episode.clone();
    ids.dedup();
    ids.sort_unstable();
    ids.dedup();
    let n_val = ((ids.len() as Scalar) * fraction).round() as usize;
    if n_val == 0 || n_val >= ids.len() {
        return Err(Error::config(
            "mbe.val_fraction",
            format!(
                "{fraction} of {} episodes leaves no training or no validation episode",
                ids.len()
            ),
        ));
    }
    let mut rng = stream(seed, "mbe/split");
    ids.shuffle(&mut rng);
    let mut val: Vec<usize> = ids[..n_val].to_vec();
    val.sort_unstable();
    let is_val = |e: usize| val.binary_search(&e).is_ok();
    Ok((
        data.episodes_where(|e| !is_val(e)),
        data.episodes_where(is_val),
    ))
}

/// Where a model-based member's rollouts learn when an episode ends (besides the horizon,
/// which always ends them).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum Termination {
    /// The task's declared rule: a goal, termination regions (the paper's environments'
    /// known rules; the default).
    #[cfg_attr(
        feature = "cli",
        value(help = "the spec's rule: goal, terminate_outside, terminate_inside")
    )]
    #[default]
    Declared,
    /// A classifier fitted on the log's terminations, per member.
    #[cfg_attr(
        feature = "cli",
        value(help = "each member learns when episodes end from the log's terminations")
    )]
    Learned,
    /// None: rollouts end only at the horizon.
    #[cfg_attr(feature = "cli", value(help = "rollouts end only at the horizon"))]
    None,
}

impl Termination {
    /// Every choice, in the order `--help` lists them.
    pub const ALL: [Termination; 3] = [
        Termination::Declared,
        Termination::Learned,
        Termination::None,
    ];

    /// The name used on the command line and in configurations.
    pub fn name(self) -> &'static str {
        match self {
            Termination::Declared => "declared",
            Termination::Learned => "learned",
            Termination::None => "none",
        }
    }

    /// Whether this is the default (configurations leave it out).
    pub fn is_declared(&self) -> bool {
        *self == Termination::Declared
    }
}

impl std::fmt::Display for Termination {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Termination {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        Termination::ALL
            .into_iter()
            .find(|t| t.name() == s)
            .ok_or_else(|| {
                Error::config(
                    "termination",
                    format!("{s:?} is not one of declared, learned, none"),
                )
            })
    }
}
