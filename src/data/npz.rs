//! NumPy archives (`.npz`, as `numpy.savez` and `numpy.savez_compressed` write them):
//! reading every array of one, with its shape and values, and finding a log's arrays in
//! it by D4RL's or Minari's names (see [`super::arrays`] for how they become a log).
//! Behind the `npz` feature (on in the command-line tool), so the lean library has no
//! archive reader.
//!
//! Arrays are read in any byte order and in C or Fortran order (returned in C order).
//! Numbers may be `float32`/`float64`, any integer type or `bool`; strings (a policy's
//! activation) `str` or `bytes`. Object (pickled) arrays are refused. Every error names
//! the archive, the array and, for a value, its index.

use std::collections::BTreeMap;
use std::io::Read;

use npyz::{DType, NpyFile, Order, TypeChar};

use super::arrays::{ArrayNames, LogArrays};
use crate::states::States;
use crate::{Error, Result, Scalar};

/// The values of one array, flat in C order.
#[derive(Clone, Debug, PartialEq)]
pub enum NpyValues {
    /// `float32` or `float64` values (`float32` widened exactly).
    Float(Vec<Scalar>),
    /// Values of any integer type.
    Int(Vec<i128>),
    /// `bool` values.
    Bool(Vec<bool>),
    /// Strings (`str` or UTF-8 `bytes`).
    Text(Vec<String>),
}

/// One array of an archive.
#[derive(Clone, Debug, PartialEq)]
pub struct NpyArray {
    /// Its shape (empty for a 0-d array).
    pub shape: Vec<usize>,
    /// Its values.
    pub values: NpyValues,
    /// Its NumPy type string, e.g. `<f4` (for messages).
    pub dtype: String,
}

impl NpyArray {
    /// Number of values.
    pub fn len(&self) -> usize {
        self.shape.iter().product()
    }

    /// Whether the array holds no value.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Every array of one archive, by name (the member's file name without `.npy`).
#[derive(Clone, Debug, PartialEq)]
pub struct Npz {
    /// The archive's name (for messages).
    pub source: String,
    /// Its arrays.
    pub arrays: BTreeMap<String, NpyArray>,
}

/// Shape of an array of `n` rows: `n` (a vector), or `n x width` with `width` given or
/// any (`None`).
#[derive(Clone, Copy)]
enum Rows {
    Vector,
    Matrix(Option<usize>),
}

impl Npz {
    /// An error about array `name` (`index`: where in it, if a value is wrong).
    pub fn err(&self, name: &str, index: Option<String>, reason: impl Into<String>) -> Error {
        let location = match index {
            Some(i) => format!("array {name}, index {i}"),
            None => format!("array {name}"),
        };
        Error::Parse {
            path: self.source.clone(),
            location,
            reason: reason.into(),
        }
    }

    fn archive_err(source: &str, reason: impl Into<String>) -> Error {
        Error::Parse {
            path: source.to_string(),
            location: "archive".into(),
            reason: reason.into(),
        }
    }

    /// Reads every array of the archive in `bytes`; `source` names it in errors.
    ///
    /// # Errors
    /// [`Error::Parse`] when the bytes are not a zip archive, a member is not an `.npy`
    /// array, or an array is malformed, truncated or of a type listed as refused in the
    /// [module documentation](self).
    pub fn parse(bytes: &[u8], source: &str) -> Result<Self> {
        let mut archive = zip::ZipArchive::new(std::io::Cursor::new(bytes)).map_err(|e| {
            Self::archive_err(source, format!("not a readable .npz (zip) archive: {e}"))
        })?;
        let mut arrays = BTreeMap::new();
        for i in 0..archive.len() {
            let mut member = archive
                .by_index(i)
                .map_err(|e| Self::archive_err(source, format!("member {i}: {e}")))?;
            if member.is_dir() {
                continue;
            }
            let file = member
                .name()
                .map_err(|e| Self::archive_err(source, format!("member {i}: {e}")))?
                .to_string();
            let Some(name) = file.strip_suffix(".npy") else {
                return Err(Self::archive_err(
                    source,
                    format!("member {file:?} is not a .npy array"),
                ));
            };
            let size = member.size();
            let array = read_array(&mut member, size).map_err(|reason| Error::Parse {
                path: source.to_string(),
                location: format!("array {name}"),
                reason,
            })?;
            arrays.insert(name.to_string(), array);
        }
        if arrays.is_empty() {
            return Err(Self::archive_err(source, "the archive holds no array"));
        }
        Ok(Npz {
            source: source.to_string(),
            arrays,
        })
    }

    /// Array `name`, or an error saying it is missing (with `why` it is needed).
    pub fn require(&self, name: &str, why: &str) -> Result<&NpyArray> {
        self.arrays.get(name).ok_or_else(|| {
            let names: Vec<&str> = self.arrays.keys().map(String::as_str).collect();
            self.err(
                name,
                None,
                format!("missing ({why}); the archive holds {}", names.join(", ")),
            )
        })
    }

    /// Checks that `array` has `n` rows of the given shape and returns its width (1 for
    /// a vector, or an `n x 1` matrix read as one).
    fn check_rows(
        &self,
        name: &str,
        array: &NpyArray,
        n: Option<usize>,
        rows: Rows,
    ) -> Result<usize> {
        let shape = &array.shape;
        let (got_rows, width) = match (rows, shape.as_slice()) {
            (Rows::Vector, [r]) | (Rows::Vector, [r, 1]) => (*r, 1),
            (Rows::Matrix(_), [r]) => (*r, 1),
            (Rows::Matrix(_), [r, w]) => (*r, *w),
            _ => {
                let want = match rows {
                    Rows::Vector => "one value per transition (shape (n,))",
                    Rows::Matrix(_) => "one row per transition (shape (n, width))",
                };
                return Err(self.err(name, None, format!("shape {shape:?}; expected {want}")));
            }
        };
        if let Some(n) = n
            && got_rows != n
        {
            return Err(self.err(name, None, format!("{got_rows} rows, but actions has {n}")));
        }
        if let Rows::Matrix(Some(w)) = rows
            && width != w
        {
            return Err(self.err(name, None, format!("rows of {width} values, expected {w}")));
        }
        Ok(width)
    }

    /// Array `name`'s values as numbers (floats, or integers converted exactly).
    pub fn numbers(&self, name: &str, array: &NpyArray) -> Result<Vec<Scalar>> {
        match &array.values {
            NpyValues::Float(v) => Ok(v.clone()),
            NpyValues::Int(v) => v
                .iter()
                .enumerate()
                .map(|(i, &x)| {
                    let f = x as Scalar;
                    if f as i128 == x {
                        Ok(f)
                    } else {
                        Err(self.err(
                            name,
                            Some(i.to_string()),
                            format!("{x} is not exactly a float"),
                        ))
                    }
                })
                .collect(),
            _ => Err(self.err(
                name,
                None,
                format!(
                    "dtype {} is not numeric; expected float32 or float64",
                    array.dtype
                ),
            )),
        }
    }

    /// Array `name` as flags: `bool`, or numbers that are each 0 or 1.
    fn flags(&self, name: &str, array: &NpyArray) -> Result<Vec<bool>> {
        if let NpyValues::Bool(v) = &array.values {
            return Ok(v.clone());
        }
        let numbers = self.numbers(name, array)?;
        numbers
            .iter()
            .enumerate()
            .map(|(i, &x)| match x {
                0.0 => Ok(false),
                1.0 => Ok(true),
                _ => Err(self.err(
                    name,
                    Some(i.to_string()),
                    format!("{x} is not a flag (0 or 1)"),
                )),
            })
            .collect()
    }

    /// The `actions` array as action indices: integers (any type, shape `(n,)` or
    /// `(n, 1)`), floats holding whole numbers, or a one-hot float array `(n, A)`.
    fn actions(&self, array: &NpyArray) -> Result<Vec<usize>> {
        let name = "actions";
        let width = self.check_rows(name, array, None, Rows::Matrix(None))?;
        if width > 1 {
            let values = self.numbers(name, array)?;
            return values
                .chunks(width)
                .enumerate()
                .map(|(i, row)| {
                    let ones: Vec<usize> = (0..width).filter(|&j| row[j] == 1.0).collect();
                    match ones.as_slice() {
                        [a] if row.iter().all(|&x| x == 0.0 || x == 1.0) => Ok(*a),
                        _ => Err(self.err(
                            name,
                            Some(i.to_string()),
                            format!("row {row:?} is not one-hot (one 1, the rest 0)"),
                        )),
                    }
                })
                .collect();
        }
        let as_index = |i: usize, x: i128| {
            usize::try_from(x).map_err(|_| {
                self.err(
                    name,
                    Some(i.to_string()),
                    format!("{x} is not an action index (>= 0)"),
                )
            })
        };
        match &array.values {
            NpyValues::Int(v) => v.iter().enumerate().map(|(i, &x)| as_index(i, x)).collect(),
            NpyValues::Float(v) => v
                .iter()
                .enumerate()
                .map(|(i, &x)| {
                    if x.fract() == 0.0 && x.is_finite() {
                        as_index(i, x as i128)
                    } else {
                        Err(self.err(
                            name,
                            Some(i.to_string()),
                            format!("{x} is not an action index"),
                        ))
                    }
                })
                .collect(),
            _ => Err(self.err(
                name,
                None,
                format!(
                    "dtype {}: expected integer actions or a one-hot float array",
                    array.dtype
                ),
            )),
        }
    }

    /// Which spelling of the end flags the archive uses.
    fn end_flag_names(&self) -> Result<ArrayNames> {
        let has = |n: &str| self.arrays.contains_key(n);
        let d4rl = has("terminals") || has("timeouts");
        let minari = has("terminations") || has("truncations");
        let names = match (d4rl, minari) {
            (true, true) => {
                return Err(self.err(
                    "terminals",
                    None,
                    "the archive mixes D4RL's terminals/timeouts with Minari's \
                     terminations/truncations; keep one pair",
                ));
            }
            (true, false) => ArrayNames::D4rl,
            (false, true) => ArrayNames::Minari,
            (false, false) => {
                let names: Vec<&str> = self.arrays.keys().map(String::as_str).collect();
                return Err(Error::Parse {
                    path: self.source.clone(),
                    location: "archive".into(),
                    reason: format!(
                        "no episode-end flags: expected terminals and timeouts (D4RL) or \
                         terminations and truncations (Minari); the archive holds {}",
                        names.join(", ")
                    ),
                });
            }
        };
        for name in [names.terminations(), names.truncations()] {
            self.require(
                name,
                "episode ends need both flags; all false if no episode ended that way",
            )?;
        }
        Ok(names)
    }

    /// The log's arrays, by D4RL's names (`observations, actions, rewards, terminals,
    /// timeouts`, optional `next_observations`) or Minari's (`terminations,
    /// truncations` for the flags); other arrays are ignored.
    ///
    /// # Errors
    /// [`Error::Parse`] naming the array when one is missing, both spellings are mixed,
    /// a shape or dtype is wrong, or a value is not an action or a flag.
    pub fn log_arrays(&self) -> Result<LogArrays> {
        let actions = self.actions(self.require("actions", "one action per transition")?)?;
        let n = actions.len();
        self.log_arrays_with(actions, n)
    }

    /// The log's arrays with continuous actions: `actions` of float values, shape `(n,
    /// k)` (or `(n,)` for `k = 1`), each finite (values, never one-hot); the other arrays
    /// as [`log_arrays`](Self::log_arrays) reads them.
    ///
    /// # Errors
    /// As [`log_arrays`](Self::log_arrays), and naming the action array's index when a
    /// row is not `k` wide or a value is not finite.
    pub fn continuous_log_arrays(&self, k: usize) -> Result<LogArrays<States>> {
        let name = "actions";
        let array = self.require(name, "one action vector per transition")?;
        self.check_rows(name, array, None, Rows::Matrix(Some(k)))?;
        let values = self.numbers(name, array)?;
        if let Some(i) = values.iter().position(|v| !v.is_finite()) {
            let at = format!("[{}, {}]", i / k, i % k);
            return Err(self.err(
                name,
                Some(at),
                format!("{} is not a finite number", values[i]),
            ));
        }
        let actions = States::from_flat(k, values)?;
        let n = actions.len();
        self.log_arrays_with(actions, n)
    }

    /// Every array but the actions, checked against `n` transitions.
    fn log_arrays_with<A>(&self, actions: A, n: usize) -> Result<LogArrays<A>> {
        let names = self.end_flag_names()?;
        let n = Some(n);
        let observations = self.require("observations", "the states")?;
        let state_dim = self.check_rows("observations", observations, None, Rows::Matrix(None))?;
        let next_observations = match self.arrays.get("next_observations") {
            Some(next) => {
                self.check_rows("next_observations", next, n, Rows::Matrix(Some(state_dim)))?;
                Some(self.numbers("next_observations", next)?)
            }
            None => None,
        };
        let rewards = self.require("rewards", "one reward per transition")?;
        self.check_rows("rewards", rewards, n, Rows::Vector)?;
        let mut flags = Vec::new();
        for name in [names.terminations(), names.truncations()] {
            let array = &self.arrays[name];
            self.check_rows(name, array, n, Rows::Vector)?;
            flags.push(self.flags(name, array)?);
        }
        let truncations = flags.pop().unwrap_or_default();
        let terminations = flags.pop().unwrap_or_default();
        let behavior = match super::behavior::array_column(self.arrays.keys().map(String::as_str))
            .map_err(|why| Self::archive_err(&self.source, why))?
        {
            Some(column) => {
                let array = &self.arrays[column.name()];
                self.check_rows(column.name(), array, n, Rows::Vector)?;
                let values = self.numbers(column.name(), array)?;
                Some(super::behavior::Propensities { column, values })
            }
            None => None,
        };
        Ok(LogArrays {
            state_dim,
            observations: self.numbers("observations", observations)?,
            next_observations,
            actions,
            rewards: self.numbers("rewards", rewards)?,
            terminations,
            truncations,
            names,
            behavior,
        })
    }
}

/// A reader counting the bytes read through it.
struct Counting<'c, R> {
    inner: R,
    count: &'c std::cell::Cell<u64>,
}

impl<R: Read> Read for Counting<'_, R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = self.inner.read(buf)?;
        self.count.set(self.count.get() + n as u64);
        Ok(n)
    }
}

/// Reads one `.npy` member of `size` bytes (uncompressed).
fn read_array(reader: &mut impl Read, size: u64) -> std::result::Result<NpyArray, String> {
    let header_bytes = std::cell::Cell::new(0);
    let counting = Counting {
        inner: reader,
        count: &header_bytes,
    };
    let npy = NpyFile::new(counting).map_err(|e| format!("not a .npy array: {e}"))?;
    let size = size.saturating_sub(header_bytes.get());
    let shape: Vec<usize> = npy
        .shape()
        .iter()
        .map(|&s| usize::try_from(s).map_err(|_| format!("dimension {s} is too large")))
        .collect::<std::result::Result<_, _>>()?;
    let len = shape
        .iter()
        .try_fold(1usize, |acc, &s| acc.checked_mul(s))
        .ok_or("its shape overflows")?;
    let DType::Plain(ty) = npy.dtype() else {
        return Err("structured (record) arrays are not supported; save plain arrays".into());
    };
    let dtype = ty.to_string();
    let item = ty.num_bytes().unwrap_or(1).max(1) as u64;
    if (len as u64).saturating_mul(item) > size {
        return Err(format!(
            "shape {shape:?} of {dtype} needs {} bytes of values, the member holds {size} \
             (truncated?)",
            (len as u64).saturating_mul(item)
        ));
    }
    let order = npy.order();
    let io = |e: std::io::Error| format!("reading its values: {e}");
    let values = match (ty.type_char(), ty.size_field()) {
        (TypeChar::Float, 4) => NpyValues::Float(
            npy.into_vec::<f32>()
                .map_err(io)?
                .into_iter()
                .map(Scalar::from)
                .collect(),
        ),
        (TypeChar::Float, 8) => NpyValues::Float(npy.into_vec::<f64>().map_err(io)?),
        (TypeChar::Int, 1) => ints(npy.into_vec::<i8>().map_err(io)?),
        (TypeChar::Int, 2) => ints(npy.into_vec::<i16>().map_err(io)?),
        (TypeChar::Int, 4) => ints(npy.into_vec::<i32>().map_err(io)?),
        (TypeChar::Int, 8) => ints(npy.into_vec::<i64>().map_err(io)?),
        (TypeChar::Uint, 1) => ints(npy.into_vec::<u8>().map_err(io)?),
        (TypeChar::Uint, 2) => ints(npy.into_vec::<u16>().map_err(io)?),
        (TypeChar::Uint, 4) => ints(npy.into_vec::<u32>().map_err(io)?),
        (TypeChar::Uint, 8) => ints(npy.into_vec::<u64>().map_err(io)?),
        (TypeChar::Bool, _) => NpyValues::Bool(npy.into_vec::<bool>().map_err(io)?),
        (TypeChar::UnicodeStr, _) => NpyValues::Text(npy.into_vec::<String>().map_err(io)?),
        (TypeChar::ByteStr, _) => NpyValues::Text(
            npy.into_vec::<Vec<u8>>()
                .map_err(io)?
                .into_iter()
                .map(|b| String::from_utf8(b).map_err(|_| "bytes are not UTF-8 text".to_string()))
                .collect::<std::result::Result<_, _>>()?,
        ),
        (TypeChar::Object, _) => {
            return Err("object (pickled) arrays are not supported; save numeric arrays".into());
        }
        _ => {
            return Err(format!(
                "dtype {dtype} is not supported (floats, integers, bool, str)"
            ));
        }
    };
    let values = match order {
        Order::C => values,
        Order::Fortran => to_c_order(values, &shape),
    };
    Ok(NpyArray {
        shape,
        values,
        dtype,
    })
}

fn ints<T: Into<i128>>(v: Vec<T>) -> NpyValues {
    NpyValues::Int(v.into_iter().map(Into::into).collect())
}

/// Values stored in Fortran order (first index fastest), reordered to C order.
fn to_c_order(values: NpyValues, shape: &[usize]) -> NpyValues {
    fn reorder<T: Clone>(v: Vec<T>, shape: &[usize]) -> Vec<T> {
        let n = v.len();
        let mut out = Vec::with_capacity(n);
        let mut index = vec![0usize; shape.len()];
        for _ in 0..n {
            // Offset of `index` in Fortran order.
            let (mut at, mut stride) = (0, 1);
            for (i, &s) in index.iter().zip(shape) {
                at += i * stride;
                stride *= s;
            }
            out.push(v[at].clone());
            // Advance `index` in C order (last index fastest).
            for (i, &s) in index.iter_mut().zip(shape).rev() {
                *i += 1;
                if *i < s {
                    break;
                }
                *i = 0;
            }
        }
        out
    }
    match values {
        NpyValues::Float(v) => NpyValues::Float(reorder(v, shape)),
        NpyValues::Int(v) => NpyValues::Int(reorder(v, shape)),
        NpyValues::Bool(v) => NpyValues::Bool(reorder(v, shape)),
        NpyValues::Text(v) => NpyValues::Text(reorder(v, shape)),
    }
}
