//! A run of [`LANES`] neighbouring pixels of one pass, whose keys are hashed together:
//! each pixel's key, its pass's and its set's ([`SamplerSetup::pixel`]'s), and from them
//! the pixels' samplers and adaptive sampling's roulette. One pixel's keys are chains of
//! murmur hashes, eight dependent 64-bit multiplies; where the CPU has AVX-512DQ they run
//! for the whole run at once, eight lanes to a multiply (`sampling::avx512`). The keys are
//! those of one pixel at a time, bit for bit.

#[cfg(target_arch = "x86_64")]
use super::avx512;
use super::rng::{hash_dim, hash_with, mix64, unit_f32, GOLDEN};
use super::{PixelSampler, SamplerSetup, Share};
#[cfg(target_arch = "x86_64")]
use crate::simd::Avx512;
use crate::simd::LANES;

/// The dimension the adaptive choice hashes: far past any the integrator numbers.
const ROULETTE_DIM: u64 = u64::MAX;

/// The samplers of pixels `first .. first + LANES` (row-major) in one pass.
pub struct PixelRun<'a> {
    setup: &'a SamplerSetup,
    share: &'a Share,
    /// The pass's index among its share's passes.
    index: u32,
    first: u64,
    /// Each pixel's key, its pass's key and its set's key, by lane.
    keys: [[u64; LANES]; 3],
}

impl SamplerSetup {
    /// The pixels `first .. first + LANES` (row-major) in pass `pass`, their keys hashed
    /// together. Pixels past the image's end get keys, which nothing reads.
    pub fn run(&self, first: u64, pass: u32) -> PixelRun<'_> {
        let (share, index) = self.share_of(pass);
        // `hash_with(pixel_key, tag)`'s hash of the tag, the same for every pixel.
        let tag = mix64(self.set_tag(share, index).wrapping_add(GOLDEN));
        let [pixel, set] = pixel_and_set_keys(share.seed, first, tag);
        let sample = pixel.map(|k| hash_dim(k, index as u64));
        PixelRun {
            setup: self,
            share,
            index,
            first,
            keys: [pixel, sample, set],
        }
    }
}

/// The keys of pixels `first ..` under `seed`, and their sets' keys, `tag` being the set's
/// tag hashed: in AVX-512 lanes where the CPU has them.
fn pixel_and_set_keys(seed: u64, first: u64, tag: u64) -> [[u64; LANES]; 2] {
    #[cfg(target_arch = "x86_64")]
    if let Some(avx) = Avx512::detect() {
        return avx512::keys(avx, seed, first, tag);
    }
    one_at_a_time(seed, first, tag)
}

/// [`pixel_and_set_keys`] one pixel at a time.
fn one_at_a_time(seed: u64, first: u64, tag: u64) -> [[u64; LANES]; 2] {
    let pixel: [u64; LANES] =
        std::array::from_fn(|l| hash_with(seed, first.wrapping_add(l as u64)));
    [pixel, pixel.map(|k| mix64(k ^ tag))]
}

impl<'a> PixelRun<'a> {
    /// The sampler of pixel `first + i`.
    pub fn pixel(&self, i: usize) -> PixelSampler<'a> {
        let keys = [self.keys[0][i], self.keys[1][i], self.keys[2][i]];
        let pixel = self.first.wrapping_add(i as u64);
        self.setup.sampler(self.share, self.index, pixel, keys)
    }

    /// A uniform number in `[0, 1)` for adaptive sampling's choice of whether this pass
    /// renders pixel `first + i` ([`crate::adaptive`]): drawn apart from every numbered
    /// dimension, so the passes a pixel renders are no particular strata of its pattern,
    /// and without making the pixel's sampler, which a skipped pixel does not need.
    pub fn roulette(&self, i: usize) -> f32 {
        unit_f32(hash_dim(self.keys[1][i], ROULETTE_DIM))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampling::{Effect, SamplerKind};

    #[test]
    fn a_runs_samplers_are_each_pixels_own() {
        // Every kind, halves and one whole pattern, an isolated effect, passes across sets
        // (16 samples: sets of 8 or 16 passes), and runs anywhere, up to the end of `u64`.
        for kind in [
            SamplerKind::Jittered,
            SamplerKind::Poisson,
            SamplerKind::Sobol,
        ] {
            let setups = [
                SamplerSetup::new(kind, 16, 5),
                SamplerSetup::whole(kind, 16, 9),
                SamplerSetup::new(kind, 16, 5).isolating(Some(Effect::Light)),
            ];
            for setup in &setups {
                for pass in [0, 1, 2, 7, 8, 17, 40] {
                    for first in [0, 8, 613, 1 << 40, u64::MAX - 3] {
                        let run = setup.run(first, pass);
                        for i in 0..LANES {
                            let pixel = first.wrapping_add(i as u64);
                            let (a, b) = (run.pixel(i), setup.pixel(pixel, pass));
                            let keys = |s: &PixelSampler| {
                                [s.pixel_key, s.sample_key, s.set_key, s.frozen_key]
                            };
                            assert_eq!(keys(&a), keys(&b), "pixel {pixel}, pass {pass}");
                            assert_eq!((a.index, a.in_set), (b.index, b.in_set));
                            let roulette = unit_f32(hash_dim(b.sample_key, ROULETTE_DIM));
                            assert_eq!(run.roulette(i).to_bits(), roulette.to_bits());
                        }
                    }
                }
            }
        }
        // The lanes' path (where the CPU has one) against one pixel at a time.
        let mut x = 1u64;
        for _ in 0..300 {
            let [seed, first, tag] = [1, 2, 3].map(|k| {
                x = mix64(x ^ k);
                x
            });
            let got = pixel_and_set_keys(seed, first, tag);
            assert_eq!(got, one_at_a_time(seed, first, tag), "{seed} {first} {tag}");
        }
    }
}
