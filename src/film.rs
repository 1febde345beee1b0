//! The progressive film: per-pixel sums of every pass in `f64`, kept apart for even and odd
//! passes, resolved to linear means on demand.
//!
//! `f64` sums matter: after 2^26 samples of magnitude ~10 an `f32` running sum can no
//! longer absorb a new sample (its ulp exceeds the sample) and the mean drifts by tens of
//! percent. The even/odd split gives an error estimate without a reference image: the
//! halves are independent estimates (the samplers give each half a pattern of its own), so
//! half their RMS difference estimates the RMSE of their mean.

use crate::color::{luminance, Rgb};
use glam::DVec3;

/// Accumulated samples of a `width x height` image, row-major, row 0 at the top.
#[derive(Clone, Debug)]
pub struct Film {
    width: u32,
    height: u32,
    even: Vec<DVec3>,
    odd: Vec<DVec3>,
    passes: u32,
}

impl Film {
    /// An empty film. Fails, rather than aborting, when the memory cannot be had.
    pub fn new(width: u32, height: u32) -> Result<Self, String> {
        let n = width as usize * height as usize;
        let zeros = || -> Result<Vec<DVec3>, String> {
            let mut v = Vec::new();
            v.try_reserve_exact(n)
                .map_err(|_| format!("cannot allocate a film of {width} x {height} pixels"))?;
            v.resize(n, DVec3::ZERO);
            Ok(v)
        };
        Ok(Self {
            width,
            height,
            even: zeros()?,
            odd: zeros()?,
            passes: 0,
        })
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// Passes accumulated so far.
    pub fn passes(&self) -> u32 {
        self.passes
    }

    /// Adds one complete pass: one sample per pixel, row-major.
    pub fn add_pass(&mut self, samples: &[Rgb]) {
        assert_eq!(samples.len(), self.even.len(), "a pass covers every pixel");
        let sums = if self.passes.is_multiple_of(2) {
            &mut self.even
        } else {
            &mut self.odd
        };
        for (sum, s) in sums.iter_mut().zip(samples) {
            *sum += s.as_dvec3();
        }
        self.passes += 1;
    }

    /// Forgets every pass.
    pub fn clear(&mut self) {
        self.even.fill(DVec3::ZERO);
        self.odd.fill(DVec3::ZERO);
        self.passes = 0;
    }

    /// The mean of every pass per pixel, linear radiance (black before the first pass).
    pub fn resolve(&self) -> Vec<Rgb> {
        let inv = 1.0 / self.passes.max(1) as f64;
        self.even
            .iter()
            .zip(&self.odd)
            .map(|(e, o)| ((*e + *o) * inv).as_vec3())
            .collect()
    }

    /// Estimated RMS error of the resolved luminance, from the even/odd half difference;
    /// `None` before two passes.
    pub fn estimated_rmse(&self) -> Option<f64> {
        if self.passes < 2 {
            return None;
        }
        let (ne, no) = (self.passes.div_ceil(2) as f64, (self.passes / 2) as f64);
        let sq: f64 = self
            .even
            .iter()
            .zip(&self.odd)
            .map(|(e, o)| {
                let d = luminance((*e / ne - *o / no).as_vec3()) as f64;
                d * d
            })
            .sum();
        // Var(even - odd) = s2/ne + s2/no; Var(mean of all) = s2/(ne + no).
        let ratio = (1.0 / (ne + no)) / (1.0 / ne + 1.0 / no);
        Some((sq / self.even.len() as f64 * ratio).sqrt())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampling::rng::{hash_with, unit_f32};

    #[test]
    fn mean_of_2_pow_26_samples_does_not_drift() {
        // Samples uniform in [0, 20): f64 sums stay within 1e-6 of the exact mean, where a
        // naive f32 running sum stalls at 2^24 * 2 and is off by about 20%.
        let mut film = Film::new(1, 1).unwrap();
        let mut exact = 0.0f64;
        let mut naive = 0.0f32;
        let n = 1u32 << 26;
        for i in 0..n {
            let v = 20.0 * unit_f32(hash_with(99, i as u64));
            film.add_pass(&[Rgb::splat(v)]);
            exact += v as f64;
            naive += v;
        }
        let exact = exact / n as f64;
        let mean = film.resolve()[0].x as f64;
        assert!((mean - exact).abs() < 1e-6, "film {mean} vs {exact}");
        let naive = (naive / n as f32) as f64;
        assert!(
            (naive - exact).abs() / exact > 0.1,
            "naive f32 should fail, got {naive}"
        );
    }

    #[test]
    fn error_estimate_tracks_the_true_error() {
        // Noise of sd 1 per sample on 4096 pixels: RMSE after 64 passes is 1/8.
        let mut film = Film::new(64, 64).unwrap();
        for pass in 0..64u64 {
            let samples: Vec<Rgb> = (0..4096u64)
                .map(|p| {
                    // Sum of 12 uniforms minus 6: near-normal, sd 1.
                    let g: f32 = (0..12)
                        .map(|k| unit_f32(hash_with(pass * 4096 + p, k)))
                        .sum::<f32>()
                        - 6.0;
                    Rgb::splat(g)
                })
                .collect();
            film.add_pass(&samples);
        }
        let est = film.estimated_rmse().unwrap();
        assert!((est - 0.125).abs() < 0.0125, "estimate {est}");
    }

    #[test]
    fn refuses_impossible_allocations() {
        assert!(Film::new(u32::MAX, u32::MAX).is_err());
    }
}
