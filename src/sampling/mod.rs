//! Sample generation: which point in `[0, 1)^2` a pixel gets for each sampled dimension
//! (pixel area, lens, time, light, reflection and transmission lobes) in each pass, and the
//! warps that map those points onto disks, cones and spheres.
//!
//! A [`PixelSampler`] is made per (pixel, pass) and hands out one 2D point per numbered
//! dimension, so pass `k` of pixel `p` always sees the same numbers, and dimension `d` means
//! the same thing (say, the first light at the first bounce) in every pass. Every sampler
//! serves every dimension.

pub mod poisson;
pub mod rng;
pub mod sobol;
pub mod warp;

use crate::math::Point2;
use poisson::Pattern;
use rng::{hash_with, permute, unit_f32, unit_pair};
use std::sync::Arc;

/// The largest `f32` below 1.
const ONE_MINUS_ULP: f32 = 1.0 - f32::EPSILON / 2.0;

/// The sample patterns a scene can ask for (`[render] sampler`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default)]
pub enum SamplerKind {
    /// Cook's jittered n x n stratification in every dimension, with an independent
    /// per-pixel shuffle of strata per dimension (so dimensions are uncorrelated).
    #[default]
    Jittered,
    /// Independent uniform points.
    Random,
    /// A Poisson-disk pattern of `samples` points (see [`poisson`]), toroidally shifted and
    /// reordered per pixel and dimension.
    Poisson,
    /// Owen-scrambled Sobol (see [`sobol`]): stratified at every power of two, with no
    /// sample count fixed in advance.
    Sobol,
}

impl SamplerKind {
    /// Every kind with its scene-file name.
    pub const ALL: [(SamplerKind, &'static str); 4] = [
        (SamplerKind::Jittered, "jittered"),
        (SamplerKind::Random, "random"),
        (SamplerKind::Poisson, "poisson"),
        (SamplerKind::Sobol, "sobol"),
    ];

    /// The scene-file name.
    pub fn name(self) -> &'static str {
        Self::ALL
            .iter()
            .find(|(k, _)| *k == self)
            .map_or("?", |(_, n)| *n)
    }

    /// The kind with this scene-file name.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.iter().find(|(_, n)| *n == name).map(|(k, _)| *k)
    }
}

/// What every pixel's sampler shares: the pattern, the target sample count and the seed.
#[derive(Clone, Debug, PartialEq)]
pub struct SamplerSetup {
    kind: SamplerKind,
    /// Side of the stratification grid, `ceil(sqrt(samples))`; a set is `side^2` passes.
    side: u32,
    /// The Poisson-disk pattern, for [`SamplerKind::Poisson`] only.
    pattern: Option<Arc<Pattern>>,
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
        let pattern = (kind == SamplerKind::Poisson).then(|| {
            let n = samples.min(poisson::MAX_POINTS as u64) as usize;
            Arc::new(Pattern::new(n, hash_with(seed, 0x9015)))
        });
        Self {
            kind,
            side: side as u32,
            pattern,
            seed,
        }
    }

    /// The sampler of one pixel (row-major index) in one pass.
    pub fn pixel(&self, pixel: u64, pass: u32) -> PixelSampler<'_> {
        let pixel_key = hash_with(self.seed, pixel);
        // Which set of passes this one belongs to, and its place in it, once per pixel
        // rather than per dimension (integer division is slow).
        let set_size = match (self.kind, &self.pattern) {
            (SamplerKind::Poisson, Some(p)) => p.points.len() as u32,
            _ => self.side * self.side,
        };
        PixelSampler {
            setup: self,
            pixel_key,
            sample_key: hash_with(pixel_key, pass as u64),
            pass,
            set: pass / set_size,
            in_set: pass % set_size,
        }
    }
}

/// The 2D sample points of one pixel in one pass, one point per numbered dimension.
#[derive(Clone, Debug)]
pub struct PixelSampler<'a> {
    setup: &'a SamplerSetup,
    pixel_key: u64,
    sample_key: u64,
    pass: u32,
    set: u32,
    in_set: u32,
}

impl PixelSampler<'_> {
    /// The point of dimension `dim`, in `[0, 1)^2`.
    pub fn get_2d(&self, dim: u32) -> Point2 {
        match (self.setup.kind, &self.setup.pattern) {
            (SamplerKind::Jittered, _) => self.jittered(dim),
            (SamplerKind::Poisson, Some(pattern)) => self.poisson(dim, pattern),
            (SamplerKind::Sobol, _) => {
                let [a, b] = sobol::scrambled_2d(self.pass, hash_with(self.pixel_key, dim as u64));
                Point2::new(unit_f32((a as u64) << 32), unit_f32((b as u64) << 32))
            }
            (SamplerKind::Random | SamplerKind::Poisson, _) => {
                Point2::from(unit_pair(hash_with(self.sample_key, dim as u64)))
            }
        }
    }

    /// Pass `k` lands in stratum `perm(k mod side^2)` of this dimension's own permutation;
    /// each further run of `side^2` passes draws a fresh permutation, so a sample target
    /// raised past one set keeps adding stratified sets.
    fn jittered(&self, dim: u32) -> Point2 {
        let jitter = unit_pair(hash_with(self.sample_key, dim as u64));
        let side = self.setup.side;
        let cells = side * side;
        let perm_key = hash_with(
            self.pixel_key,
            ((self.set as u64) << 32) | dim as u64 | 1 << 63,
        );
        let stratum = permute(self.in_set, cells, perm_key as u32);
        let (cx, cy) = (stratum % side, stratum / side);
        let inv = 1.0 / side as f32;
        // min() keeps the point inside its cell (and below 1) when the sum rounds up.
        let below = |c: u32, j: f32| ((c as f32 + j) * inv).min(((c + 1) as f32 * inv).next_down());
        Point2::new(below(cx, jitter[0]), below(cy, jitter[1]))
    }

    /// Pass `k` takes point `perm(k mod n)` of the pattern, shifted on the torus; each
    /// further run of `n` passes draws a fresh order and shift.
    fn poisson(&self, dim: u32, pattern: &Pattern) -> Point2 {
        let n = pattern.points.len() as u32;
        let key = hash_with(
            self.pixel_key,
            ((self.set as u64) << 32) | dim as u64 | 1 << 62,
        );
        let p = pattern.points[permute(self.in_set, n, key as u32) as usize];
        let shift = Point2::from(unit_pair(hash_with(key, 1)));
        // Both terms are below 1, so one subtraction wraps; the min guards the sum rounding
        // to exactly 1.0.
        let wrap = |v: f32| (if v >= 1.0 { v - 1.0 } else { v }).min(ONE_MINUS_ULP);
        Point2::new(wrap(p.x + shift.x), wrap(p.y + shift.y))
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

    fn points_seeded(
        kind: SamplerKind,
        samples: u32,
        seed: u64,
        pixel: u64,
        dim: u32,
    ) -> Vec<Point2> {
        let setup = SamplerSetup::new(kind, samples, seed);
        (0..samples)
            .map(|pass| setup.pixel(pixel, pass).get_2d(dim))
            .collect()
    }

    proptest::proptest! {
        #[test]
        fn every_sampler_gives_n_points_in_the_unit_square(
            k in 0usize..4, samples in 1u32..80, seed: u64, pixel in 0u64..1_000_000, dim in 0u32..12,
        ) {
            let kind = SamplerKind::ALL[k].0;
            let pts = points_seeded(kind, samples, seed, pixel, dim);
            proptest::prop_assert_eq!(pts.len(), samples as usize);
            for p in pts {
                proptest::prop_assert!(p.x >= 0.0 && p.x < 1.0 && p.y >= 0.0 && p.y < 1.0, "{:?}", p);
            }
        }

        #[test]
        fn poisson_points_keep_their_minimum_distance(
            samples in 2u32..64, seed: u64, pixel in 0u64..1_000_000, dim in 0u32..12,
        ) {
            let setup = SamplerSetup::new(SamplerKind::Poisson, samples, seed);
            let r = setup.pattern.as_ref().unwrap().min_distance;
            let pts = points_seeded(SamplerKind::Poisson, samples, seed, pixel, dim);
            for (i, a) in pts.iter().enumerate() {
                for b in &pts[i + 1..] {
                    // The toroidal shift keeps distances up to rounding of the wrap.
                    proptest::prop_assert!(poisson::torus_distance(*a, *b) >= r * (1.0 - 1e-5));
                }
            }
        }

        #[test]
        fn sobol_prefixes_are_elementary_nets(
            m in 1u32..7, seed: u64, pixel in 0u64..1_000_000, dim in 0u32..12,
        ) {
            // 2^m points: every elementary interval of area 2^-m (2^a x 2^(m-a) cells)
            // holds exactly one point.
            let n = 1u32 << m;
            let pts = points_seeded(SamplerKind::Sobol, n, seed, pixel, dim);
            for a in 0..=m {
                let (cols, rows) = (1u32 << a, 1u32 << (m - a));
                let mut cells = vec![0u8; n as usize];
                for p in &pts {
                    let c = (p.y * rows as f32) as u32 * cols + (p.x * cols as f32) as u32;
                    cells[c as usize] += 1;
                }
                proptest::prop_assert!(cells.iter().all(|&c| c == 1), "{}x{}: {:?}", cols, rows, cells);
            }
        }
    }

    #[test]
    fn sampler_names_round_trip() {
        for (k, n) in SamplerKind::ALL {
            assert_eq!(SamplerKind::from_name(n), Some(k));
            assert_eq!(k.name(), n);
        }
    }
}
