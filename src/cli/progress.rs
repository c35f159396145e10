//! Progress display: the library's bars ([`ssw::progress_bars`]), under the names the
//! subcommands use.

pub use ssw::progress_bars::{Bars, Terminal as Progress};
