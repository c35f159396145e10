//! JSON form of networks (feature `json`): exact round trips of every value, in
//! either precision.

use super::float::Float;
use super::mlp::Network;
use crate::{Error, Result};

impl Network<f64> {
    /// An `f64` network from [`Network::to_json`]'s output
    /// ([`from_json_in`](Network::from_json_in) for another precision).
    ///
    /// # Errors
    /// As [`from_json_in`](Network::from_json_in).
    pub fn from_json(text: &str) -> Result<Self> {
        Self::from_json_in(text)
    }
}

impl<T: Float> Network<T> {
    /// The network as a JSON document; [`Network::from_json_in`] restores it bit-exactly.
    ///
    /// # Errors
    /// If serialization fails (it does not for a valid network).
    pub fn to_json(&self) -> Result<String> {
        serde_json::to_string(self).map_err(|e| Error::input("network", e.to_string()))
    }

    /// A network in precision `T` from [`Network::to_json`]'s output; the spec and
    /// parameter shapes are validated.
    ///
    /// # Errors
    /// [`Error::Parse`] with the position, for malformed JSON or a network that does not
    /// validate.
    pub fn from_json_in(text: &str) -> Result<Self> {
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
