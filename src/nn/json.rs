//! JSON form of networks (feature `json`): exact round trips of every value, in
//! either precision.

use super::float::Float;
use super::mlp::Network;
use crate::{Error, Result};

impl<T: Float> Network<T> {
    /// The network as a JSON document; [`Network::from_json`] restores it bit-exactly.
    pub fn to_json(&self) -> Result<String> {
        serde_json::to_string(self).map_err(|e| Error::input("network", e.to_string()))
    }

    /// A network from [`Network::to_json`]'s output; the spec and parameter shapes are
    /// validated.
    pub fn from_json(text: &str) -> Result<Self> {
        serde_json::from_str(text).map_err(|e| Error::Parse {
            path: "<network>".into(),
            location: if e.line() == 0 {
                "document".into()
            } else {
                format!("line {}, column {}", e.line(), e.column())
            },
            reason: e.to_string(),
        })
    }
}
