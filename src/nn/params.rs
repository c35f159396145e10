//! Parameter storage: every tensor of a network in one flat buffer.
//!
//! A [`Params`] holds a [`ParamLayout`] (the shape of each tensor) and one contiguous
//! `Vec` with all values, each tensor stored column-major at its offset. Gradients and
//! Adam's moments use the same layout, so optimizer updates are single flat loops and a
//! network serializes as one vector of numbers.

use faer::{MatMut, MatRef};
use serde::{Deserialize, Serialize};

use super::float::Float;
use crate::{Error, Result};

/// Index of one tensor in a [`ParamLayout`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ParamId(pub usize);

/// The shapes of a set of tensors and where each starts in the flat buffer.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ParamLayout {
    shapes: Vec<(usize, usize)>,
}

impl ParamLayout {
    /// An empty layout.
    pub fn new() -> Self {
        Self::default()
    }

    /// Appends a `rows x cols` tensor and returns its id.
    pub fn push(&mut self, rows: usize, cols: usize) -> ParamId {
        self.shapes.push((rows, cols));
        ParamId(self.shapes.len() - 1)
    }

    /// Number of tensors.
    pub fn len(&self) -> usize {
        self.shapes.len()
    }

    /// Whether the layout has no tensors.
    pub fn is_empty(&self) -> bool {
        self.shapes.is_empty()
    }

    /// Shape of tensor `id`.
    pub fn shape(&self, id: ParamId) -> (usize, usize) {
        self.shapes[id.0]
    }

    /// Total number of scalars.
    pub fn total(&self) -> usize {
        self.shapes.iter().map(|(r, c)| r * c).sum()
    }

    fn offsets(&self) -> Vec<usize> {
        let mut offsets = Vec::with_capacity(self.shapes.len() + 1);
        let mut at = 0;
        offsets.push(0);
        for (r, c) in &self.shapes {
            at += r * c;
            offsets.push(at);
        }
        offsets
    }
}

/// Values of every tensor of a layout, in one flat column-major buffer.
#[derive(Clone, Debug, PartialEq)]
pub struct Params<T: Float = f64> {
    layout: ParamLayout,
    offsets: Vec<usize>,
    data: Vec<T>,
}

/// On-disk form of [`Params`]: the layout and the flat values.
#[derive(Serialize, Deserialize)]
#[serde(bound = "T: Float")]
struct ParamsRepr<T: Float> {
    layout: ParamLayout,
    data: Vec<T>,
}

impl<T: Float> Serialize for Params<T> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        ParamsRepr {
            layout: self.layout.clone(),
            data: self.data.clone(),
        }
        .serialize(s)
    }
}

impl<'de, T: Float> Deserialize<'de> for Params<T> {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        let repr = ParamsRepr::<T>::deserialize(d)?;
        Params::from_data_in(repr.layout, repr.data).map_err(serde::de::Error::custom)
    }
}

impl Params<f64> {
    /// All-zero `f64` values for `layout` ([`zeros_in`](Params::zeros_in) for another
    /// precision).
    pub fn zeros(layout: ParamLayout) -> Self {
        Self::zeros_in(layout)
    }

    /// `f64` values for `layout` from a flat buffer
    /// ([`from_data_in`](Params::from_data_in) for another precision).
    ///
    /// # Errors
    /// As [`from_data_in`](Params::from_data_in).
    pub fn from_data(layout: ParamLayout, data: Vec<f64>) -> Result<Self> {
        Self::from_data_in(layout, data)
    }
}

impl<T: Float> Params<T> {
    /// All-zero values for `layout`, in precision `T`.
    pub fn zeros_in(layout: ParamLayout) -> Self {
        let offsets = layout.offsets();
        let data = vec![T::ZERO; layout.total()];
        Params {
            layout,
            offsets,
            data,
        }
    }

    /// Values for `layout` from a flat buffer.
    ///
    /// # Errors
    /// If the length does not match the layout or a value is not finite.
    pub fn from_data_in(layout: ParamLayout, data: Vec<T>) -> Result<Self> {
        if data.len() != layout.total() {
            return Err(Error::shape(
                "parameter values",
                format!("{} numbers for the layout", layout.total()),
                data.len(),
            ));
        }
        if let Some(i) = data.iter().position(|v| !v.is_finite()) {
            return Err(Error::NonFinite {
                context: format!("parameter value {i}"),
            });
        }
        let offsets = layout.offsets();
        Ok(Params {
            layout,
            offsets,
            data,
        })
    }

    /// Zeros with the same layout as `self`.
    pub fn zeros_like(&self) -> Self {
        Params::zeros_in(self.layout.clone())
    }

    /// The layout.
    pub fn layout(&self) -> &ParamLayout {
        &self.layout
    }

    /// All values, flat.
    pub fn as_slice(&self) -> &[T] {
        &self.data
    }

    /// All values, flat and mutable.
    pub fn as_mut_slice(&mut self) -> &mut [T] {
        &mut self.data
    }

    /// Tensor `id`, flat (column-major).
    pub fn slice(&self, id: ParamId) -> &[T] {
        &self.data[self.offsets[id.0]..self.offsets[id.0 + 1]]
    }

    /// Tensor `id`, flat and mutable.
    pub fn slice_mut(&mut self, id: ParamId) -> &mut [T] {
        &mut self.data[self.offsets[id.0]..self.offsets[id.0 + 1]]
    }

    /// Tensor `id` as a faer matrix view.
    pub fn view(&self, id: ParamId) -> MatRef<'_, T> {
        let (r, c) = self.layout.shape(id);
        MatRef::from_column_major_slice(self.slice(id), r, c)
    }

    /// Tensor `id` as a mutable faer matrix view.
    pub fn view_mut(&mut self, id: ParamId) -> MatMut<'_, T> {
        let (r, c) = self.layout.shape(id);
        MatMut::from_column_major_slice_mut(self.slice_mut(id), r, c)
    }

    /// Sets every value to zero (keeps the allocation).
    pub fn fill_zero(&mut self) {
        self.data.fill(T::ZERO);
    }

    /// Copies every value from `other`, which must have the same layout.
    ///
    /// # Panics
    /// If the layouts differ (a programming error: target networks are clones).
    #[track_caller]
    pub fn copy_from(&mut self, other: &Params<T>) {
        assert_eq!(self.layout, other.layout, "copy_from: layouts differ");
        self.data.copy_from_slice(&other.data);
    }
}
