//! Reading a log file of either kind: a NumPy archive (`.npz`, recognised by its zip
//! signature; needs the `npz` feature, see [`super::npz`] and [`super::arrays`]) or a text
//! log ([`Log::parse`]). Apart from the log's parsers, so that neither format's module
//! needs the other.

use super::log::Log;
#[cfg(not(feature = "npz"))]
use super::log::parse_err;
use crate::{Error, Result};

impl Log {
    /// Reads a log file: a NumPy archive (`.npz`, recognised by its zip signature; needs
    /// the `npz` feature) or a text log ([`parse`](Self::parse)).
    ///
    /// # Errors
    /// If the file cannot be read, or as [`parse`](Self::parse) and the archive readers.
    pub fn load(path: &std::path::Path, n_actions: usize) -> Result<Self> {
        let (bytes, source) = read_log(path)?;
        if bytes.starts_with(b"PK") {
            return from_npz(&bytes, &source);
        }
        Self::parse(&bytes, &source, n_actions)
    }
}

/// A log file's bytes and its name for messages.
fn read_log(path: &std::path::Path) -> Result<(Vec<u8>, String)> {
    let bytes = std::fs::read(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })?;
    Ok((bytes, path.display().to_string()))
}

impl Log<crate::states::States> {
    /// Reads a log file with `k`-dimensional continuous actions: a NumPy archive (float
    /// `actions` of shape `n x k`; needs the `npz` feature) or a text log
    /// ([`parse_continuous`](Self::parse_continuous)).
    ///
    /// # Errors
    /// If the file cannot be read, or as the parsers.
    pub fn load_continuous(path: &std::path::Path, k: usize) -> Result<Self> {
        let (bytes, source) = read_log(path)?;
        if bytes.starts_with(b"PK") {
            return continuous_from_npz(&bytes, &source, k);
        }
        Self::parse_continuous(&bytes, &source, k)
    }
}

#[cfg(feature = "npz")]
fn continuous_from_npz(bytes: &[u8], source: &str, k: usize) -> Result<Log<crate::states::States>> {
    super::npz::Npz::parse(bytes, source)?
        .continuous_log_arrays(k)?
        .into_log(source)
}

#[cfg(not(feature = "npz"))]
fn continuous_from_npz(_: &[u8], source: &str, _: usize) -> Result<Log<crate::states::States>> {
    Err(parse_err(
        source,
        1,
        "a NumPy archive (.npz) needs the `npz` feature; convert it to the transition CSV",
    ))
}

#[cfg(feature = "npz")]
fn from_npz(bytes: &[u8], source: &str) -> Result<Log> {
    super::npz::Npz::parse(bytes, source)?
        .log_arrays()?
        .into_log(source)
}

#[cfg(not(feature = "npz"))]
fn from_npz(_: &[u8], source: &str) -> Result<Log> {
    Err(parse_err(
        source,
        1,
        "a NumPy archive (.npz) needs the `npz` feature; convert it to the transition CSV",
    ))
}
