//! What a task's actions are: one of `n` discrete choices, or a point in a box of
//! per-dimension bounds (torques, forces, joint commands).
//!
//! Models read an action through its *encoding*: a one-hot row for a discrete action,
//! the values mapped from their bounds onto `[-1, 1]` for a box (the same fixed map as
//! states, docs/method.md §1). [`ActionSpace::width`] is that encoding's width.
//!
//! ```
//! use ssw::env::{ActionBox, ActionSpace};
//! let torque = ActionSpace::Box(ActionBox::new(vec![-2.0], vec![2.0]).unwrap());
//! assert_eq!(torque.width(), 1);
//! assert_eq!(torque.to_string(), "box [-2, 2]");
//! assert_eq!(ActionSpace::Discrete(3).width(), 3);
//! ```

use crate::{Error, Result, Scalar};

/// A box of actions: per dimension an inclusive finite lower and upper bound, `low < high`.
#[derive(Clone, Debug, PartialEq)]
pub struct ActionBox {
    low: Vec<Scalar>,
    high: Vec<Scalar>,
}

impl ActionBox {
    /// A box from its bounds.
    ///
    /// # Errors
    /// If there is no dimension, the lengths differ, or a bound is not finite with
    /// `low < high`; the message names the dimension.
    pub fn new(low: Vec<Scalar>, high: Vec<Scalar>) -> Result<Self> {
        if low.is_empty() {
            return Err(Error::config("action_low", "needs at least one dimension"));
        }
        if low.len() != high.len() {
            return Err(Error::config(
                "action_high",
                format!("has {} bounds, `action_low` has {}", high.len(), low.len()),
            ));
        }
        for (j, (&lo, &hi)) in low.iter().zip(&high).enumerate() {
            if !(lo.is_finite() && hi.is_finite() && lo < hi) {
                return Err(Error::config(
                    format!("action_low[{j}], action_high[{j}]"),
                    format!("need finite bounds with low < high, got {lo} and {hi}"),
                ));
            }
        }
        Ok(ActionBox { low, high })
    }

    /// Number of action dimensions.
    pub fn dim(&self) -> usize {
        self.low.len()
    }

    /// Lower bound per dimension.
    pub fn low(&self) -> &[Scalar] {
        &self.low
    }

    /// Upper bound per dimension.
    pub fn high(&self) -> &[Scalar] {
        &self.high
    }

    /// Whether every value of `action` lies within its bounds (NaN does not).
    pub fn contains(&self, action: &[Scalar]) -> bool {
        action.len() == self.dim()
            && action
                .iter()
                .zip(self.low.iter().zip(&self.high))
                .all(|(&v, (&lo, &hi))| v >= lo && v <= hi)
    }

    /// The first dimension of `action` outside its bounds, if any.
    pub fn violation(&self, action: &[Scalar]) -> Option<usize> {
        action
            .iter()
            .zip(self.low.iter().zip(&self.high))
            .position(|(&v, (&lo, &hi))| !(v >= lo && v <= hi))
    }

    /// Clamps every value into its bounds (NaN is left as is, for the caller's checks).
    pub fn clamp(&self, action: &mut [Scalar]) {
        for (v, (&lo, &hi)) in action.iter_mut().zip(self.low.iter().zip(&self.high)) {
            *v = v.clamp(lo, hi);
        }
    }

    /// Value `v` of dimension `j` mapped from its bounds onto `[-1, 1]`.
    ///
    /// # Panics
    /// If `j` is not a dimension.
    #[track_caller]
    pub fn scale(&self, j: usize, v: Scalar) -> Scalar {
        let (lo, hi) = (self.low[j], self.high[j]);
        2.0 * (v - lo) / (hi - lo) - 1.0
    }

    /// The inverse of [`scale`](Self::scale): `u` in `[-1, 1]` onto dimension `j`'s bounds.
    ///
    /// # Panics
    /// If `j` is not a dimension.
    #[track_caller]
    pub fn unscale(&self, j: usize, u: Scalar) -> Scalar {
        let (lo, hi) = (self.low[j], self.high[j]);
        lo + (u + 1.0) * 0.5 * (hi - lo)
    }
}

/// A task's actions (see the [module documentation](self)).
#[derive(Clone, Debug, PartialEq)]
pub enum ActionSpace {
    /// One of `n` actions, `0..n`.
    Discrete(usize),
    /// A vector within per-dimension bounds.
    Box(ActionBox),
}

impl ActionSpace {
    /// Width of an action's encoding as a model input: `n` (one-hot) for a discrete
    /// space, the number of dimensions for a box.
    pub fn width(&self) -> usize {
        match self {
            ActionSpace::Discrete(n) => *n,
            ActionSpace::Box(b) => b.dim(),
        }
    }

    /// The number of discrete actions, or `None` for a box.
    pub fn n_discrete(&self) -> Option<usize> {
        match self {
            ActionSpace::Discrete(n) => Some(*n),
            ActionSpace::Box(_) => None,
        }
    }

    /// The box, or `None` for a discrete space.
    pub fn as_box(&self) -> Option<&ActionBox> {
        match self {
            ActionSpace::Discrete(_) => None,
            ActionSpace::Box(b) => Some(b),
        }
    }
}

impl std::fmt::Display for ActionSpace {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ActionSpace::Discrete(n) => write!(f, "{n} discrete actions"),
            ActionSpace::Box(b) => {
                f.write_str("box")?;
                for (j, (lo, hi)) in b.low.iter().zip(&b.high).enumerate() {
                    write!(f, "{} [{lo}, {hi}]", if j == 0 { "" } else { " x" })?;
                }
                Ok(())
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bounds_are_checked_and_named() {
        let e = ActionBox::new(vec![-1.0, 0.0], vec![1.0, 0.0]).unwrap_err();
        assert!(e.to_string().contains("action_low[1]"), "{e}");
        let e = ActionBox::new(vec![-1.0], vec![1.0, 2.0]).unwrap_err();
        assert!(e.to_string().contains("action_high"), "{e}");
        assert!(ActionBox::new(vec![], vec![]).is_err());
        assert!(ActionBox::new(vec![Scalar::NAN], vec![1.0]).is_err());
    }

    #[test]
    fn scaling_maps_the_bounds_onto_minus_one_and_one_and_back() {
        let b = ActionBox::new(vec![-2.0, 0.0], vec![2.0, 10.0]).unwrap();
        assert_eq!(b.scale(0, -2.0), -1.0);
        assert_eq!(b.scale(1, 10.0), 1.0);
        assert_eq!(b.scale(1, 5.0), 0.0);
        for u in [-1.0, -0.3, 0.0, 0.7, 1.0] {
            assert!((b.scale(1, b.unscale(1, u)) - u).abs() < 1e-15);
        }
        let mut a = [3.0, -1.0];
        assert_eq!(b.violation(&a), Some(0));
        b.clamp(&mut a);
        assert_eq!(a, [2.0, 0.0]);
        assert!(b.contains(&a));
        assert_eq!(b.violation(&[0.0, Scalar::NAN]), Some(1));
    }
}
