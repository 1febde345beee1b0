//! Sample generation: which point in `[0, 1)^2` a pixel gets for each sampled dimension
//! (pixel area, light, reflection lobe) in each pass, and the warps that map those points
//! onto disks, cones and spheres.
//!
//! A [`PixelSampler`] is made per (pixel, pass) and hands out one 2D point per numbered
//! dimension, so pass `k` of pixel `p` always sees the same numbers, and dimension `d` means
//! the same thing (say, the first light at the first bounce) in every pass.

pub mod rng;
pub mod warp;

use crate::math::Point2;
use rng::{hash_with, permute, unit_pair};

/// The sample patterns a scene can ask for (`[render] sampler`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum SamplerKind {
    /// Cook's jittered n x n stratification in every dimension, with an independent
    /// per-pixel shuffle of strata per dimension (so dimensions are uncorrelated).
    #[default]
    Jittered,
    /// Independent uniform points.
    Random,
}

impl SamplerKind {
    /// Every kind with its scene-file name.
    pub const ALL: [(SamplerKind, &'static str); 2] = [
        (SamplerKind::Jittered, "jittered"),
        (SamplerKind::Random, "random"),
    ];

    /// The scene-file name.
    pub fn name(self) -> &'static str {
        Self::ALL
            .iter()
            .find(|(k, _)| *k == self)
            .map(|(_, n)| *n)
            .unwrap_or("?")
    }

    /// The kind with this scene-file name.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.iter().find(|(_, n)| *n == name).map(|(k, _)| *k)
    }
}

/// What every pixel's sampler shares: the pattern, the target sample count and the seed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SamplerSetup {
    kind: SamplerKind,
    /// Side of the stratification grid, `ceil(sqrt(samples))`; a set is `side^2` passes.
    side: u32,
    seed: u64,
}

impl SamplerSetup {
    /// A setup for `samples` samples per pixel (at least 1).
    pub fn new(kind: SamplerKind, samples: u32, seed: u64) -> Self {
        let samples = samples.max(1) as u64;
        let mut side = (samples as f64).sqrt().ceil() as u64;
        while side * side < samples {
            side += 1;
        }
        Self {
            kind,
            side: side as u32,
            seed,
        }
    }

    /// The sampler of one pixel (row-major index) in one pass.
    pub fn pixel(&self, pixel: u64, pass: u32) -> PixelSampler {
        let pixel_key = hash_with(self.seed, pixel);
        PixelSampler {
            kind: self.kind,
            side: self.side,
            pixel_key,
            sample_key: hash_with(pixel_key, pass as u64),
            pass,
        }
    }
}

/// The stream of 2D sample points of one pixel in one pass, one point per dimension.
#[derive(Clone, Debug)]
pub struct PixelSampler {
    kind: SamplerKind,
    side: u32,
    pixel_key: u64,
    sample_key: u64,
    pass: u32,
}

impl PixelSampler {
    /// The point of dimension `dim`, in `[0, 1)^2`.
    pub fn get_2d(&self, dim: u32) -> Point2 {
        let jitter = unit_pair(hash_with(self.sample_key, dim as u64));
        match self.kind {
            SamplerKind::Random => Point2::from(jitter),
            SamplerKind::Jittered => self.jittered(dim, jitter),
        }
    }

    /// Pass `k` lands in stratum `perm(k mod side^2)` of this dimension's own permutation;
    /// each further run of `side^2` passes draws a fresh permutation, so a sample target
    /// raised past one set keeps adding stratified sets.
    fn jittered(&self, dim: u32, jitter: [f32; 2]) -> Point2 {
        let cells = self.side * self.side;
        let set = self.pass / cells;
        let perm_key = hash_with(self.pixel_key, ((set as u64) << 32) | dim as u64 | 1 << 63);
        let stratum = permute(self.pass % cells, cells, perm_key as u32);
        let (cx, cy) = (stratum % self.side, stratum / self.side);
        let inv = 1.0 / self.side as f32;
        // min() keeps the point inside its cell (and below 1) when the sum rounds up.
        let below = |c: u32, j: f32| ((c as f32 + j) * inv).min(((c + 1) as f32 * inv).next_down());
        Point2::new(below(cx, jitter[0]), below(cy, jitter[1]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn points(kind: SamplerKind, samples: u32, pixel: u64, dim: u32) -> Vec<Point2> {
        let setup = SamplerSetup::new(kind, samples, 3);
        (0..samples)
            .map(|pass| setup.pixel(pixel, pass).get_2d(dim))
            .collect()
    }

    #[test]
    fn jittered_puts_one_point_in_each_stratum_of_every_dimension() {
        for (samples, side) in [(16u32, 4u32), (9, 3), (10, 4)] {
            for dim in 0..4 {
                let mut cells = vec![0; (side * side) as usize];
                for p in points(SamplerKind::Jittered, samples, 11, dim) {
                    assert!(p.x >= 0.0 && p.x < 1.0 && p.y >= 0.0 && p.y < 1.0);
                    let c = (p.y * side as f32) as u32 * side + (p.x * side as f32) as u32;
                    cells[c as usize] += 1;
                }
                assert!(
                    cells.iter().all(|&c| c <= 1),
                    "{samples} spp dim {dim}: {cells:?}"
                );
                assert_eq!(cells.iter().sum::<i32>(), samples as i32);
            }
        }
    }

    #[test]
    fn dimensions_are_shuffled_independently() {
        // With the same permutation in two dimensions, pass k would sit in the same stratum
        // in both; independent shuffles make that rare (expected 16 * 1/16 = 1 coincidence).
        let a = points(SamplerKind::Jittered, 256, 5, 0);
        let b = points(SamplerKind::Jittered, 256, 5, 1);
        let same = a
            .iter()
            .zip(&b)
            .filter(|(p, q)| {
                (p.x * 16.0) as u32 == (q.x * 16.0) as u32
                    && (p.y * 16.0) as u32 == (q.y * 16.0) as u32
            })
            .count();
        assert!(
            same < 8,
            "{same} of 256 passes share strata across dimensions"
        );
    }

    #[test]
    fn samples_depend_only_on_seed_pixel_pass_and_dimension() {
        let setup = SamplerSetup::new(SamplerKind::Jittered, 16, 9);
        let a = setup.pixel(42, 5).get_2d(3);
        let _ = setup.pixel(43, 5).get_2d(3);
        assert_eq!(a, setup.pixel(42, 5).get_2d(3));
        assert_ne!(a, setup.pixel(42, 6).get_2d(3));
        assert_ne!(a, setup.pixel(42, 5).get_2d(4));
    }

    #[test]
    fn sampler_names_round_trip() {
        for (k, n) in SamplerKind::ALL {
            assert_eq!(SamplerKind::from_name(n), Some(k));
            assert_eq!(k.name(), n);
        }
    }
}
