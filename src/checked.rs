//! Configurations that passed their checks: [`Checked`].
//!
//! After linfa's `ParamGuard`: a configuration's `check()` validates every field once and
//! returns a `Checked<Config>`; the functions that fit with it take the checked type, so no
//! entry point can forget the check and none repeats it. A `Checked` dereferences to the
//! configuration it holds and cannot be built, or changed, without the check.
//!
//! ```
//! use ssw::ope::FqeConfig;
//!
//! let checked = FqeConfig::default().check()?;
//! assert_eq!(checked.batch, 32);
//! let bad = FqeConfig { batch: 0, ..FqeConfig::default() };
//! assert!(bad.check().is_err());
//! # Ok::<(), ssw::Error>(())
//! ```

use std::ops::Deref;

/// A configuration whose `check()` passed (see the [module documentation](self)).
#[derive(Clone, Debug, PartialEq)]
pub struct Checked<C>(C);

impl<C> Checked<C> {
    /// Wraps `config`, which its own `check()` has just validated.
    pub(crate) fn after_check(config: C) -> Self {
        Checked(config)
    }

    /// The configuration, for changing and checking again.
    pub fn into_inner(self) -> C {
        self.0
    }
}

impl<C> Deref for Checked<C> {
    type Target = C;

    fn deref(&self) -> &C {
        &self.0
    }
}
