//! Which rule `ssw combine` applies ([`CombineRule`]), by the name `--rule` and the
//! Python package's `combine` take.

use crate::{Error, Result};

/// How `ssw combine` combines the methods.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum CombineRule {
    /// Soft stability weighting per tuple, and SSWPR with partial rollouts.
    #[default]
    #[cfg_attr(
        feature = "cli",
        value(help = "soft stability weighting per tuple (and SSWPR with partial_rollouts)")
    )]
    Ssw,
    /// The mean of the methods' medians.
    #[cfg_attr(feature = "cli", value(help = "the mean of the methods' medians"))]
    Avg,
    /// OPERA's global weights from each method's bootstrap values.
    #[cfg_attr(
        feature = "cli",
        value(help = "OPERA's global weights from each method's bootstrap values")
    )]
    Opera,
    /// BVFT's selection of one member or median from the logged transitions.
    #[cfg_attr(
        feature = "cli",
        value(help = "BVFT's selection of one member or median from the logged transitions")
    )]
    Bvft,
    /// SSW against the methods' pooled reference spreads (PSSW, docs/method.md §9.1).
    #[cfg_attr(
        feature = "cli",
        value(help = "SSW against the methods' pooled reference spreads (PSSW)")
    )]
    Pssw,
}

impl std::str::FromStr for CombineRule {
    type Err = Error;

    /// A rule by its name as `ssw combine --rule` takes it (`ssw`, `avg`, `opera`,
    /// `bvft`, `pssw`), in any case.
    fn from_str(s: &str) -> Result<Self> {
        match s.to_ascii_lowercase().as_str() {
            "ssw" => Ok(CombineRule::Ssw),
            "avg" => Ok(CombineRule::Avg),
            "opera" => Ok(CombineRule::Opera),
            "bvft" => Ok(CombineRule::Bvft),
            "pssw" => Ok(CombineRule::Pssw),
            _ => Err(Error::config(
                "rule",
                format!("`{s}` is not a rule (expected ssw, avg, opera, bvft or pssw)"),
            )),
        }
    }
}
