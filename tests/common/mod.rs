//! Helpers shared by the integration tests.
#![allow(dead_code)]

use quickcheck::{Gen, QuickCheck};

/// A QuickCheck runner with a pinned seed, so a failure reproduces on every run; set
/// `QUICKCHECK_SEED` to explore other streams. It must see `tests` cases pass (discarded
/// cases are redrawn, up to 20 times as many in all): a property whose cases are all
/// discarded fails instead of passing vacuously.
pub fn qc(tests: u64) -> QuickCheck {
    let seed = std::env::var("QUICKCHECK_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(0x5eed_5eed_u64);
    QuickCheck::new()
        .rng(Gen::from_size_and_seed(100, seed))
        .tests(tests)
        .max_tests(tests * 20)
        .min_tests_passed(tests)
}
