//! One pass's samplers: what every pixel's keys in pass `k` are hashed from, worked out
//! once per pass (a row of pixels, in the renderer), and from it each pixel's sampler and
//! adaptive sampling's roulette.
//!
//! A pixel's keys (its pass's and its set's, and for Sobol its own: [`PixelSampler`]'s)
//! are each one [`hash_dim`] of the pixel's index under a key of the pass: two or three
//! 128-bit multiplies a pixel. They were chains of murmur hashes of the pixel's own key,
//! eight dependent multiplies, and a fifth of a pinhole scene's sample generation. The
//! pass's keys are murmur hashes of the share's seed, each of a tag of its own, so that
//! they are unrelated and each pixel's keys are terms of unrelated Weyl sequences
//! ([`hash_dim`]'s terms): the same in any order, on any thread.

use super::rng::{hash_dim, hash_with, unit_f32};
use super::{PixelSampler, SamplerKind, SamplerSetup, Share};

/// The dimension the adaptive choice hashes: far past any the integrator numbers.
const ROULETTE_DIM: u64 = u64::MAX;

/// What the share's pixel keys hash, apart from any pass's index (below `2^32`) and any
/// set's tag (bit 63 or 62 set; [`PassSampler::set_tag`]).
const PIXEL_TAG: u64 = 1 << 61;

/// Where an extra sample's number goes in the index its keys hash ([`PassSampler::extra`]):
/// above every pixel of the largest image a scene may have.
const EXTRA_SHIFT: u32 = 40;
const _: () = assert!(crate::scene::MAX_PIXELS <= 1 << EXTRA_SHIFT);

/// The samplers of one pass: what its pixels' keys are hashed from.
#[derive(Clone, Copy, Debug)]
pub struct PassSampler<'a> {
    setup: &'a SamplerSetup,
    share: &'a Share,
    /// The pass's index among its share's passes, and its place within its set.
    index: u32,
    in_set: u32,
    /// What the pixels' pass keys and their set keys hash: one of each.
    keys: [u64; 2],
    /// What the pixels' own keys hash, for the one kind that reads them (Sobol).
    own: Option<u64>,
    /// What the frozen points' keys hash where an effect is isolated: the same in every
    /// pass and share.
    frozen: Option<u64>,
}

impl SamplerSetup {
    /// The samplers of pass `pass`.
    pub fn pass(&self, pass: u32) -> PassSampler<'_> {
        let (share, index) = self.share_of(pass);
        let set_tag = PassSampler::set_tag(self.kind, share, index);
        PassSampler {
            setup: self,
            share,
            index,
            in_set: share.set.remainder(index),
            keys: [index as u64, set_tag].map(|tag| hash_with(share.seed, tag)),
            own: (self.kind == SamplerKind::Sobol).then(|| hash_with(share.seed, PIXEL_TAG)),
            frozen: self
                .isolate
                .map(|_| hash_with(self.seed ^ 0xF0F0_F0F0, PIXEL_TAG)),
        }
    }

    /// The sampler of one pixel (row-major index) in one pass. A renderer makes a pass's
    /// keys once ([`Self::pass`]) and its pixels' samplers from them.
    pub fn pixel(&self, pixel: u64, pass: u32) -> PixelSampler<'_> {
        self.pass(pass).pixel(pixel)
    }
}

impl<'a> PassSampler<'a> {
    /// What the key of the set of passes that pass `index` of `share` belongs to is hashed
    /// from: the set, and whether it is jittered or Poisson, which are keyed apart.
    fn set_tag(kind: SamplerKind, share: &Share, index: u32) -> u64 {
        // Which set of passes this one belongs to, once per pass rather than per pixel or
        // dimension; the set's permutations (and Poisson shifts) are keyed by it.
        let set = share.set.quotient(index) as u64;
        let tag = match kind {
            SamplerKind::Poisson => 1 << 62,
            _ => 1 << 63,
        };
        (set << 32) | tag
    }

    /// The sampler of pixel `pixel` (row-major).
    #[inline]
    pub fn pixel(&self, pixel: u64) -> PixelSampler<'a> {
        let [sample_key, set_key] = self.keys.map(|k| hash_dim(k, pixel));
        PixelSampler {
            kind: self.setup.kind,
            isolate: self.setup.isolate,
            stratified: self.setup.stratified,
            frozen_key: self.frozen.map_or(0, |k| hash_dim(k, pixel)),
            share: self.share,
            pixel_key: self.own.map_or(0, |k| hash_dim(k, pixel)),
            sample_key,
            set_key,
            index: self.index,
            in_set: self.in_set,
        }
    }

    /// The sampler of extra sample `extra` (from 1) of pixel `pixel` in this pass, for a
    /// pixel that adaptive sampling has take more than one a pass ([`crate::adaptive`]):
    /// the pixel's pattern as an unrelated pixel follows it, so each extra sample is
    /// stratified over the passes as the pixel's own sample is, and independent of it. An
    /// isolated effect's frozen points stay the pixel's own.
    #[inline]
    pub fn extra(&self, pixel: u64, extra: u32) -> PixelSampler<'a> {
        debug_assert!(extra >= 1 && pixel < 1 << EXTRA_SHIFT);
        let mut s = self.pixel(pixel | (extra as u64) << EXTRA_SHIFT);
        s.frozen_key = self.frozen.map_or(0, |k| hash_dim(k, pixel));
        s
    }

    /// A uniform number in `[0, 1)` for adaptive sampling's choice of whether this pass
    /// renders pixel `pixel` ([`crate::adaptive`]): drawn apart from every numbered
    /// dimension, so the passes a pixel renders are no particular strata of its pattern,
    /// and without making the pixel's sampler, which a skipped pixel does not need.
    #[inline]
    pub fn roulette(&self, pixel: u64) -> f32 {
        unit_f32(hash_dim(hash_dim(self.keys[0], pixel), ROULETTE_DIM))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampling::Effect;

    #[test]
    fn a_pixels_keys_are_unrelated_across_pixels_passes_and_sets() {
        // Passes 0, 1, 17 and 40 of 16 samples in halves are each in a set of their own
        // (sets of 8 passes a half), and 0 and 1 in shares of their own: every pixel's
        // sample and set keys must differ from every other's, and its own key from every
        // other pixel's in both shares. About half the bits of neighbouring pixels' keys
        // differ (keys with a few bits flipped would correlate the per-dimension hashes).
        for kind in [
            SamplerKind::Jittered,
            SamplerKind::Poisson,
            SamplerKind::Sobol,
        ] {
            let setup = SamplerSetup::new(kind, 16, 5);
            let mut seen = std::collections::HashSet::new();
            let mut flips = Vec::new();
            for pass in [0, 1, 17, 40] {
                let p = setup.pass(pass);
                let mut before: Option<PixelSampler> = None;
                for pixel in [0u64, 1, 2, 3, 640, 641, 1 << 40, u64::MAX] {
                    let s = p.pixel(pixel);
                    let mut keys = vec![("sample", s.sample_key), ("set", s.set_key)];
                    // Only Sobol reads (so makes) a pixel's own key.
                    assert_eq!(s.pixel_key != 0, kind == SamplerKind::Sobol);
                    if pass < 2 && kind == SamplerKind::Sobol {
                        keys.push(("pixel", s.pixel_key));
                    }
                    for key in keys {
                        assert!(
                            seen.insert(key),
                            "{kind:?} pass {pass} pixel {pixel}: {key:?}"
                        );
                    }
                    if let Some(b) = before {
                        for (x, y) in [(b.sample_key, s.sample_key), (b.set_key, s.set_key)] {
                            flips.push((x ^ y).count_ones());
                        }
                    }
                    before = Some(s);
                }
            }
            // The xor of unrelated 64-bit keys has 32 bits set on average, sd 4: the mean
            // of 56 such within 2 of it (4 sd), each over 8 (6 sd).
            let mean = flips.iter().sum::<u32>() as f64 / flips.len() as f64;
            assert!((mean - 32.0).abs() < 2.0, "{kind:?}: {mean}");
            assert!(flips.iter().all(|&f| f > 8), "{kind:?}: {flips:?}");
        }
    }

    #[test]
    fn a_pass_makes_the_samplers_each_pixel_gets_alone() {
        // Every kind, halves and one whole pattern, an isolated effect, passes across sets
        // (16 samples: sets of 8 or 16 passes), and pixels anywhere, up to the end of `u64`.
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
                    let p = setup.pass(pass);
                    let (share, index) = setup.share_of(pass);
                    for pixel in [0, 8, 613, 1 << 40, u64::MAX] {
                        let s = p.pixel(pixel);
                        assert_eq!((s.index, s.in_set), (index, share.set.remainder(index)));
                        assert_eq!(
                            (s.pixel_key, s.sample_key),
                            (
                                setup.pixel(pixel, pass).pixel_key,
                                setup.pixel(pixel, pass).sample_key
                            )
                        );
                        // The pixel's own and frozen keys are the same in every pass of
                        // its share; its frozen key in every share.
                        let later = setup.pixel(pixel, pass + 2);
                        assert_eq!(later.pixel_key, s.pixel_key);
                        assert_eq!(setup.pixel(pixel, pass + 1).frozen_key, s.frozen_key);
                        assert_eq!(s.frozen_key != 0, setup.isolate.is_some());
                        let roulette = unit_f32(hash_dim(s.sample_key, ROULETTE_DIM));
                        assert_eq!(p.roulette(pixel).to_bits(), roulette.to_bits());
                    }
                }
            }
        }
    }

    #[test]
    fn an_extra_sample_follows_the_pattern_as_an_unrelated_pixel_would() {
        // Extra sample e of pixel p has the keys of pixel p + e * 2^40, which no image
        // has (so each extra is stratified over the passes as any pixel is), points of its
        // own in every dimension, and, with an effect isolated, the pixel's own frozen
        // points.
        let setup = SamplerSetup::new(SamplerKind::Jittered, 16, 5).isolating(Some(Effect::Light));
        for pass in [0, 1, 9] {
            let p = setup.pass(pass);
            for pixel in [0u64, 613, (1 << 26) - 1] {
                let own = p.pixel(pixel);
                let extras = [1u32, 2, 63].map(|e| p.extra(pixel, e));
                for (e, x) in [1u64, 2, 63].iter().zip(&extras) {
                    let alike = p.pixel(pixel + (e << EXTRA_SHIFT));
                    assert_eq!((x.sample_key, x.set_key), (alike.sample_key, alike.set_key));
                    assert_eq!(x.frozen_key, own.frozen_key);
                    assert_eq!(x.get(Effect::Pixel, 0), own.get(Effect::Pixel, 0));
                }
                let mut lights: Vec<_> = std::iter::once(&own)
                    .chain(&extras)
                    .map(|s| s.get(Effect::Light, 3))
                    .map(|q| (q.x.to_bits(), q.y.to_bits()))
                    .collect();
                lights.sort();
                lights.dedup();
                assert_eq!(lights.len(), 4, "pass {pass}, pixel {pixel}");
            }
        }
    }
}
