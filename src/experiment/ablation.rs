//! The ablations of the reproduction (docs/method.md §11, Table 8): which setting each
//! changes, a closed set named by [`AblationKind`]. Serialized (and shown in the tables)
//! by its name: `c = 0.15`, `k = 3`, `FQE rule none`, `FQE keep lowest_td`,
//! `MB termination learned`.
//!
//! ```
//! use ssw::experiment::AblationKind;
//!
//! let k: AblationKind = "c = 0.15".parse()?;
//! assert_eq!(k, AblationKind::C(0.15));
//! assert_eq!(AblationKind::FqeNoRule.to_string(), "FQE rule none");
//! # Ok::<(), ssw::Error>(())
//! ```

use std::fmt;

use serde::{Deserialize, Deserializer, Serialize, Serializer};

use crate::{Error, Scalar};

/// Which setting an ablation changes (see the [module documentation](self)).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum AblationKind {
    /// SSW and SSWPR at another quantile level `c`.
    C(Scalar),
    /// SSWPR at another partial-rollout horizon `k`.
    K(usize),
    /// FQE without its stopping rule (every member runs its whole step budget).
    FqeNoRule,
    /// FQE keeping each member's lowest held-out TD network (the earlier keep rule).
    FqeKeepLowestTd,
    /// The model-based method with each member's termination learned from its data
    /// (docs/method.md §7a) instead of the environment's known rule.
    MbTerminationLearned,
}

impl AblationKind {
    /// Whether it changes the model-based method itself (its MB estimates differ from
    /// the main run's).
    pub fn changes_mb(self) -> bool {
        self == AblationKind::MbTerminationLearned
    }
}

impl fmt::Display for AblationKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            AblationKind::C(c) => write!(f, "c = {c}"),
            AblationKind::K(k) => write!(f, "k = {k}"),
            AblationKind::FqeNoRule => f.write_str("FQE rule none"),
            AblationKind::FqeKeepLowestTd => f.write_str("FQE keep lowest_td"),
            AblationKind::MbTerminationLearned => f.write_str("MB termination learned"),
        }
    }
}

impl std::str::FromStr for AblationKind {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self, Error> {
        let bad = || {
            Error::config(
                "ablation",
                format!(
                    "{s:?} is not one of `c = <c>`, `k = <k>`, `FQE rule none`, \
                     `FQE keep lowest_td`, `MB termination learned`"
                ),
            )
        };
        if let Some(c) = s.strip_prefix("c = ") {
            return c.parse().map(AblationKind::C).map_err(|_| bad());
        }
        if let Some(k) = s.strip_prefix("k = ") {
            return k.parse().map(AblationKind::K).map_err(|_| bad());
        }
        match s {
            "FQE rule none" => Ok(AblationKind::FqeNoRule),
            "FQE keep lowest_td" => Ok(AblationKind::FqeKeepLowestTd),
            "MB termination learned" => Ok(AblationKind::MbTerminationLearned),
            _ => Err(bad()),
        }
    }
}

impl Serialize for AblationKind {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for AblationKind {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let s = String::deserialize(deserializer)?;
        s.parse().map_err(serde::de::Error::custom)
    }
}
