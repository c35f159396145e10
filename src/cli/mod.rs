//! Subcommands of the `ssw` binary; each module maps its arguments onto the library and
//! shows what it returns.

pub mod collect;
pub mod combine;
pub mod evaluate;
mod evaluate_args;
mod evaluate_many;
pub mod fit_estimators;
pub mod progress;
pub mod report;
pub mod reproduce;
pub mod seeds;
pub mod train_policies;

/// A value from its `FromStr` (for clap's `value_parser`), the library's error as text.
pub fn parse_from_str<T: std::str::FromStr<Err = ssw::Error>>(s: &str) -> Result<T, String> {
    s.parse().map_err(|e: ssw::Error| e.to_string())
}

/// Sizes the global thread pool to `threads` when given (at least 1).
pub fn install_threads(threads: Option<usize>) -> Result<(), ssw::Error> {
    if let Some(n) = threads {
        if n == 0 {
            return Err(ssw::Error::config("threads", "must be at least 1"));
        }
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
            .map_err(|e| ssw::Error::config("threads", e.to_string()))?;
    }
    Ok(())
}
