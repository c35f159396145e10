//! Seed derivation: every random stream comes from the master seed and its consumer's name.
//!
//! A consumer (an ensemble member, a data-collection run, a reference-set draw) names
//! itself with a string such as `"fqe/b1/e2/member3"`. Its stream depends only on the
//! master seed and that name, never on which thread runs it or in what order, so parallel
//! work gives byte-identical results whatever the thread count. Every stream is a
//! [`ChaCha8Rng`], whose output is portable across platforms and versions (unlike
//! `StdRng`); a test pins its first outputs so a dependency bump that changes them fails.

use rand::SeedableRng;
pub use rand_chacha::ChaCha8Rng;

/// The random generator used for every stream in the crate.
pub type Rng = ChaCha8Rng;

/// Derives a 64-bit seed from the master seed and a consumer's identity.
///
/// FNV-1a over the identity's bytes, mixed with the master seed by the SplitMix64
/// finalizer. Stable across platforms and releases (pinned by a test).
///
/// ```
/// let a = ssw::seed::derive_seed(7, "fqe/member0");
/// assert_eq!(a, ssw::seed::derive_seed(7, "fqe/member0"));
/// assert_ne!(a, ssw::seed::derive_seed(7, "fqe/member1"));
/// assert_ne!(a, ssw::seed::derive_seed(8, "fqe/member0"));
/// ```
pub fn derive_seed(master: u64, identity: &str) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for byte in identity.as_bytes() {
        h ^= u64::from(*byte);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    splitmix64(h ^ splitmix64(master))
}

/// The random stream of the consumer `identity` under `master`.
pub fn stream(master: u64, identity: &str) -> Rng {
    Rng::seed_from_u64(derive_seed(master, identity))
}

fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// A family of random streams under one label: item `i` draws from
/// `(seed, "<label>/<i>")`. Episodes, queries and rollouts name their streams this way,
/// so an item's randomness never depends on which batch or thread runs it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Streams<'a> {
    /// The master seed.
    pub seed: u64,
    /// The family's label, e.g. `"truth/2dworld/e1/repeat0"`.
    pub label: &'a str,
}

impl<'a> Streams<'a> {
    /// The streams `(seed, "<label>/<i>")`.
    pub fn new(seed: u64, label: &'a str) -> Self {
        Streams { seed, label }
    }

    /// The stream of item `i`.
    pub fn item(&self, i: usize) -> Rng {
        stream(self.seed, &format!("{}/{i}", self.label))
    }

    /// The label of a sub-family, `"<label>/<suffix>"`.
    pub fn sub_label(&self, suffix: &str) -> String {
        format!("{}/{suffix}", self.label)
    }
}
