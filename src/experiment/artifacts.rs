//! The run's artifact store: every finished artifact (data set, fitted member,
//! prediction bundle) is a JSON file `{key, value}` in the output directory, written
//! atomically, where `key` hashes everything that produced it. A rerun loads an artifact
//! whose key matches and recomputes (and overwrites) one whose key does not, so an
//! interrupted run resumes where it stopped and a changed configuration never reuses a
//! stale result.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::artifact::{load_json, save_json};
use crate::nn::{Family, InPrecision, Precision};
use crate::{Error, Result};

/// A saved artifact with the key of what produced it.
#[derive(Serialize, Deserialize)]
struct Keyed<T> {
    key: String,
    value: T,
}

/// FNV-1a (64-bit) of the JSON rendering of `inputs`: the key of an artifact.
pub fn key_of<T: Serialize + ?Sized>(inputs: &T) -> Result<String> {
    let text =
        serde_json::to_string(inputs).map_err(|e| Error::input("artifact key", e.to_string()))?;
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in text.as_bytes() {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    Ok(format!("{h:016x}"))
}

/// Keyed artifacts under one directory (or nowhere: then everything is computed).
#[derive(Debug)]
pub struct Store {
    dir: Option<PathBuf>,
    reused: AtomicUsize,
    computed: AtomicUsize,
}

impl Store {
    /// A store writing under `dir`, or computing everything when `dir` is `None`.
    pub fn new(dir: Option<&Path>) -> Self {
        Store {
            dir: dir.map(Path::to_path_buf),
            reused: AtomicUsize::new(0),
            computed: AtomicUsize::new(0),
        }
    }

    /// The file of artifact `name`, if the store has a directory.
    pub fn path(&self, name: &str) -> Option<PathBuf> {
        self.dir.as_ref().map(|d| d.join(format!("{name}.json")))
    }

    /// Loads artifact `name` if it exists with this `key`; else computes it with `make`,
    /// saves it atomically and returns it. A file that cannot be read or parsed is
    /// treated like a missing one (an interrupted writer never leaves one: saves go
    /// through a temporary file and a rename).
    pub fn get_or<T, F>(&self, name: &str, key: &str, make: F) -> Result<T>
    where
        T: Serialize + DeserializeOwned,
        F: FnOnce() -> Result<T>,
    {
        if let Some(value) = self.load(name, key) {
            return Ok(value);
        }
        let value = make()?;
        self.save(name, key, value)
    }

    /// [`get_or`](Self::get_or) for a value in either precision: its file holds the inner
    /// value (as the generic type writes it), read back in `precision`, which the `key`
    /// must encode (so a key never finds a value of the other precision).
    ///
    /// # Errors
    /// As `make`, or if the artifact cannot be written.
    pub fn get_or_in<F, M>(
        &self,
        name: &str,
        key: &str,
        precision: Precision,
        make: M,
    ) -> Result<InPrecision<F>>
    where
        F: Family,
        F::Of<f64>: Serialize + DeserializeOwned,
        F::Of<f32>: Serialize + DeserializeOwned,
        M: FnOnce() -> Result<InPrecision<F>>,
    {
        let loaded = match precision {
            Precision::F64 => self.load(name, key).map(InPrecision::F64),
            Precision::F32 => self.load(name, key).map(InPrecision::F32),
        };
        if let Some(value) = loaded {
            return Ok(value);
        }
        let value = make()?;
        self.save(name, key, value)
    }

    /// Artifact `name`, if it exists with this `key` (counted as reused); `None` for a
    /// missing, unreadable or stale file, as in [`get_or`](Self::get_or).
    pub fn load<T: DeserializeOwned>(&self, name: &str, key: &str) -> Option<T> {
        let p = self.path(name)?;
        if p.exists()
            && let Ok(k) = load_json::<Keyed<T>>(&p)
            && k.key == key
        {
            self.reused.fetch_add(1, Ordering::Relaxed);
            return Some(k.value);
        }
        None
    }

    /// Saves a computed artifact `name` under `key` (atomically; counted as computed) and
    /// returns it: for artifacts computed together, after [`load`](Self::load) found them
    /// missing.
    pub fn save<T: Serialize>(&self, name: &str, key: &str, value: T) -> Result<T> {
        self.computed.fetch_add(1, Ordering::Relaxed);
        match self.path(name) {
            Some(p) => {
                let keyed = Keyed {
                    key: key.to_string(),
                    value,
                };
                save_json(&p, &keyed)?;
                Ok(keyed.value)
            }
            None => Ok(value),
        }
    }

    /// Artifacts loaded instead of computed so far.
    pub fn reused(&self) -> usize {
        self.reused.load(Ordering::Relaxed)
    }

    /// Artifacts computed so far.
    pub fn computed(&self) -> usize {
        self.computed.load(Ordering::Relaxed)
    }
}
