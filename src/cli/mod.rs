//! Subcommands of the `ssw` binary; each module parses its arguments and calls the
//! library.

pub mod collect;
pub mod combine;
pub mod evaluate;
pub mod fit_estimators;
pub mod progress;
pub mod reproduce;
pub mod train_policies;
