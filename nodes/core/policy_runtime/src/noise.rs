//! Noise sources for randomised smoothing. The runtime never touches a global RNG: callers pass
//! a seeded generator (any [`rand::Rng`]) or their own [`NoiseSource`].

use rand_distr::{Distribution, StandardNormal};

/// Supplies standard-normal samples `N(0, 1)`.
///
/// Implemented for every [`rand::Rng`] (e.g. a seeded `rand_chacha::ChaCha8Rng`). Implement it
/// yourself to replay recorded noise or to inject adversarial noise in tests.
pub trait NoiseSource {
    /// Overwrites `out` with independent `N(0, 1)` samples.
    fn fill_standard_normal(&mut self, out: &mut [f64]);
}

impl<R: rand::Rng + ?Sized> NoiseSource for R {
    fn fill_standard_normal(&mut self, out: &mut [f64]) {
        for v in out {
            *v = StandardNormal.sample(self);
        }
    }
}

/// A [`NoiseSource`] that always yields zero: smoothing with it reproduces the base policy.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ZeroNoise;

impl NoiseSource for ZeroNoise {
    fn fill_standard_normal(&mut self, out: &mut [f64]) {
        out.fill(0.0);
    }
}

/// The noise of a deployed smoothed policy in an evaluation seeded with `seed`: ChaCha8 seeded
/// with `seed`, stream 2, drawn in step order. The trainer's final evaluation, `radar eval`,
/// `radar launch`'s in-process check and the policy node all use it, so a smoothed (`rs_rl`)
/// policy gives the same actions in process and in the graph.
pub fn deployment_noise(seed: u64) -> rand_chacha::ChaCha8Rng {
    use rand::SeedableRng as _;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(2);
    rng
}
