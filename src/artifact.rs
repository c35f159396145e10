//! Artifacts on disk: atomic writes (a temporary file in the same directory, then a
//! rename, so a reader never sees a partial file and an interruption loses nothing
//! already written) and, with the `json` feature, JSON documents.

use std::path::Path;

use crate::{Error, Result};

/// Writes `bytes` to `path` atomically, creating the directory if needed.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let io = |source| Error::Io {
        path: path.to_path_buf(),
        source,
    };
    if let Some(dir) = path.parent()
        && !dir.as_os_str().is_empty()
    {
        std::fs::create_dir_all(dir).map_err(io)?;
    }
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let tmp = path.with_file_name(format!(".{name}.tmp{}", std::process::id()));
    std::fs::write(&tmp, bytes).map_err(io)?;
    std::fs::rename(&tmp, path).map_err(io)
}

/// Writes `value` to `path` as pretty JSON, atomically (every `f64` round-trips exactly).
#[cfg(feature = "json")]
pub fn save_json<T: serde::Serialize>(path: &Path, value: &T) -> Result<()> {
    let text = serde_json::to_string_pretty(value)
        .map_err(|e| Error::input(path.display().to_string(), e.to_string()))?;
    write_atomic(path, format!("{text}\n").as_bytes())
}

/// Reads a JSON document written by [`save_json`]; errors name the file and position.
#[cfg(feature = "json")]
pub fn load_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    let text = std::fs::read_to_string(path).map_err(|source| Error::Io {
        path: path.to_path_buf(),
        source,
    })?;
    serde_json::from_str(&text).map_err(|e| Error::Parse {
        path: path.display().to_string(),
        location: if e.line() == 0 {
            "document".into()
        } else {
            format!("line {}, column {}", e.line(), e.column())
        },
        reason: e.to_string(),
    })
}
