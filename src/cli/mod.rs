//! Subcommands of the `ssw` binary; each module parses its arguments and calls the
//! library.

pub mod collect;
pub mod combine;
pub mod evaluate;
pub mod fit_estimators;
pub mod progress;
pub mod report;
pub mod reproduce;
pub mod seeds;
pub mod train_policies;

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
