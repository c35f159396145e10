//! The paper's environments by name: [`EnvId`] and their dynamics.

use serde::{Deserialize, Serialize};

use super::mountain_car::{self, MountainCar};
use super::task::Environment;
use super::two_d_world::{self, TwoDWorld};
use crate::{Error, Result};

/// The environments of the paper.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum EnvId {
    /// The 2DWorld navigation task (docs/method.md §2.1).
    #[serde(rename = "2dworld")]
    TwoDWorld,
    /// Gymnasium's Mountain Car with a 300-step horizon (docs/method.md §2.2).
    #[serde(rename = "mountaincar")]
    MountainCar,
}

static TWO_D_WORLD: TwoDWorld = TwoDWorld::new();
static MOUNTAIN_CAR: MountainCar = MountainCar::new();

impl EnvId {
    /// Both environments.
    pub const ALL: [EnvId; 2] = [EnvId::TwoDWorld, EnvId::MountainCar];

    /// The environment's dynamics.
    pub fn env(self) -> &'static dyn Environment {
        match self {
            EnvId::TwoDWorld => &TWO_D_WORLD,
            EnvId::MountainCar => &MOUNTAIN_CAR,
        }
    }

    /// The name used on the command line and in file paths.
    pub fn name(self) -> &'static str {
        match self {
            EnvId::TwoDWorld => two_d_world::NAME,
            EnvId::MountainCar => mountain_car::NAME,
        }
    }

    /// Parses [`name`](Self::name).
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "2dworld" => Ok(EnvId::TwoDWorld),
            "mountaincar" => Ok(EnvId::MountainCar),
            other => Err(Error::config(
                "env",
                format!("unknown environment {other:?} (expected 2dworld or mountaincar)"),
            )),
        }
    }
}

impl std::fmt::Display for EnvId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}
