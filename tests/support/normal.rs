//! A seeded standard-normal generator for the test helpers of crates that take no RNG
//! dependency of their own in their library (glsdc, health): rand_distr's `StandardNormal`
//! (the ziggurat, the same normals the emulator and the SIL draw) from a ChaCha8 stream, so
//! the same seed gives the same sequence. One file, included by `#[path]` from each
//! crate's `tests/common/mod.rs` (a test helper crate of its own would be a dev-dependency
//! cycle through the workspace).

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// Standard normal (and uniform) draws from one seeded stream.
pub struct Normal(ChaCha8Rng);

impl Normal {
    pub fn new(seed: u64) -> Self {
        Self(ChaCha8Rng::seed_from_u64(seed))
    }

    /// A standard normal draw.
    pub fn sample(&mut self) -> f64 {
        self.0.sample(StandardNormal)
    }

    /// Two standard normal draws.
    pub fn pair(&mut self) -> [f64; 2] {
        [self.sample(), self.sample()]
    }

    /// A uniform draw in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        self.0.random()
    }
}
