//! Progress of long work: a run reports its stages and units through [`Progress`], and a
//! front end (the CLI's bars, or [`Silent`]) shows them.

/// Progress hooks: one stage at a time, `total` units each. Called from several threads.
pub trait Progress: Sync {
    /// A stage starts.
    fn stage(&self, name: &str, total: usize);
    /// One unit of the current stage finished.
    fn advance(&self);
}

/// A [`Progress`] that shows nothing.
#[derive(Debug, Default, Clone, Copy)]
pub struct Silent;

impl Progress for Silent {
    fn stage(&self, _: &str, _: usize) {}
    fn advance(&self) {}
}
