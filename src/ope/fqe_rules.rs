//! The rules an FQE fit is configured by beyond its step: which checked network a
//! member keeps ([`KeepRule`]) and how `ssw evaluate` sets the propagation floor
//! before which none stops ([`FqeFloor`]); both parse from and print as their
//! command-line names.

use serde::{Deserialize, Serialize};

use crate::{Error, Result, Scalar};

/// How `ssw evaluate` sets FQE's `min_steps` ([`FqeConfig::floor_steps`](super::FqeConfig::floor_steps), docs/method.md §14.23).
///
/// With a target network synced every `target_every` steps, a fitted Q can reflect a
/// reward at most one step further back per sync, so after `n` syncs it misses the part
/// of the value beyond `n` steps: up to `gamma^n` of it. `Horizon` asks for enough syncs
/// that this part is at most 1% (`gamma^n <= 0.01`), or for one sync per step of the
/// task's horizon if that is fewer, capped at the budget's last TD check.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FqeFloor {
    /// Syncs to propagate the effective horizon (the default).
    #[default]
    Horizon,
    /// The stopping and keep rules alone (the paper's).
    Off,
}

impl FqeFloor {
    /// What a configuration written without the field means: [`FqeFloor::Off`].
    pub fn off() -> Self {
        FqeFloor::Off
    }

    /// Whether this is [`FqeFloor::Off`].
    pub fn is_off(&self) -> bool {
        *self == FqeFloor::Off
    }
}

impl std::str::FromStr for FqeFloor {
    type Err = Error;

    fn from_str(s: &str) -> Result<Self> {
        match s {
            "horizon" => Ok(FqeFloor::Horizon),
            "off" => Ok(FqeFloor::Off),
            _ => Err(Error::config(
                "fqe.floor",
                format!("`{s}` is not an FQE floor (expected horizon or off)"),
            )),
        }
    }
}

impl std::fmt::Display for FqeFloor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            FqeFloor::Horizon => "horizon",
            FqeFloor::Off => "off",
        })
    }
}

/// Which of its checked networks an FQE member keeps (docs/method.md §6, §14). Whatever the
/// rule, a member whose TD diverged keeps its lowest-TD network from before the
/// divergence. The default is `relative_within:1.15`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum KeepRule {
    /// The network at the check with the lowest held-out TD (the rule before the option
    /// existed).
    LowestTd,
    /// The network at the last check before training stopped.
    Last,
    /// The latest check whose TD is at most `factor` times the lowest TD so far.
    Within {
        /// How far above the lowest TD a later network may be.
        factor: Scalar,
    },
    /// The lowest held-out TD relative to the mean `|Q(s, a)|` the network predicts on
    /// the same validation transitions.
    RelativeTd,
    /// The latest check whose relative TD (as for [`KeepRule::RelativeTd`]) is at most
    /// `factor` times the lowest relative TD so far.
    RelativeWithin {
        /// How far above the lowest relative TD a later network may be.
        factor: Scalar,
    },
}

impl Default for KeepRule {
    /// `relative_within:1.15` (docs/method.md §14 item 5).
    fn default() -> Self {
        KeepRule::RelativeWithin { factor: 1.15 }
    }
}

impl KeepRule {
    /// [`KeepRule::LowestTd`] (what a configuration without the field means).
    pub fn lowest_td() -> Self {
        KeepRule::LowestTd
    }

    /// Whether this is [`KeepRule::LowestTd`].
    pub fn is_lowest_td(&self) -> bool {
        *self == KeepRule::LowestTd
    }

    /// The name used on the command line and in reports: `lowest_td`, `last`,
    /// `within:<factor>`, `relative_td`.
    pub fn name(self) -> String {
        match self {
            KeepRule::LowestTd => "lowest_td".into(),
            KeepRule::Last => "last".into(),
            KeepRule::Within { factor } => format!("within:{factor}"),
            KeepRule::RelativeTd => "relative_td".into(),
            KeepRule::RelativeWithin { factor } => format!("relative_within:{factor}"),
        }
    }
}

impl std::fmt::Display for KeepRule {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.name())
    }
}

impl std::str::FromStr for KeepRule {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        let bad = || {
            Error::config(
                "fqe.keep",
                format!(
                    "`{s}` is not a keep rule (expected lowest_td, last, relative_td, \
                     within:<factor> or relative_within:<factor>, a factor at least 1)"
                ),
            )
        };
        match s {
            "lowest_td" => Ok(KeepRule::LowestTd),
            "last" => Ok(KeepRule::Last),
            "relative_td" => Ok(KeepRule::RelativeTd),
            _ => {
                let (relative, factor) = match s.strip_prefix("relative_within:") {
                    Some(f) => (true, f),
                    None => (false, s.strip_prefix("within:").ok_or_else(bad)?),
                };
                let factor: Scalar = factor.parse().map_err(|_| bad())?;
                if !(factor.is_finite() && factor >= 1.0) {
                    return Err(bad());
                }
                Ok(if relative {
                    KeepRule::RelativeWithin { factor }
                } else {
                    KeepRule::Within { factor }
                })
            }
        }
    }
}

/// Whether a step count is 0 (a field serde leaves out then, so older outputs keep their bytes).
pub(crate) fn is_zero(v: &usize) -> bool {
    *v == 0
}
