//! Subcommands of the `ssw` binary; each module parses its arguments and calls the
//! library.

pub mod combine;
pub mod reproduce;
