//! Adaptive sampling: which pixels each pass renders, and how a pass that skips pixels
//! stays an unbiased estimate of every pixel.
//!
//! After [`WARMUP`] passes, pixel `p` renders in pass `k` only with probability `q_p`,
//! planned from the passes before `k`: proportional to the spread (standard deviation) of
//! the luminance of its rendered samples, the largest in its 3 x 3 neighbourhood, so that
//! an edge's noisy side lends its rate to the side that has not shown its noise yet. The
//! noisiest tenth of the image renders every pass, and no pixel less than [`MIN_RATE`] of
//! them. For a fixed cost this spends samples as the image's squared error asks
//! (`n_p ~ sigma_p` minimises the sum of `sigma_p^2 / n_p`), which flat, converged regions
//! ask little of.
//!
//! Skipping alone would bias each pixel towards whatever its first samples said. Instead
//! each pass contributes, for every pixel, `m + (L - m) / q` where it rendered `L` and `m`
//! where it skipped, with `m` the pixel's mean before the pass: a control variate that the
//! roulette corrects. Given the passes before, `m` and `q` are fixed and `L` is a fresh
//! sample, so the contribution's expectation is exactly the pixel's value: every pass is
//! unbiased, and the film's sums and its even/odd error estimate carry over unchanged
//! (each pass's error has mean zero given the ones before it, so the cross terms of the
//! estimate vanish as they do for independent passes). A converged pixel, whose `L` is
//! close to `m`, adds almost nothing by being skipped.
//!
//! That is exact where each pass's samples are independent of the passes before (the
//! random sampler). The stratified samplers deal a pass's strata from those the pixel's
//! earlier passes of the same set left, so `L` depends a little on what the plan saw;
//! `tests/adaptive.rs` measures what that leaves: the mean of 8 independent renders still
//! converges on a high-sample reference as `1 / sqrt(8)`.
//!
//! Determinism holds: the plan depends only on the film and the samples before the pass,
//! and the choice to render on a hashed number of (seed, pixel, pass). A render split by
//! pass ranges plans each part from its own passes, so its merge is as unbiased as a
//! one-machine render, but not the same image bit for bit.

use crate::color::{luminance, Rgb};
use crate::film::Film;
use rayon::prelude::*;

/// Passes every pixel renders before any is skipped: a spread needs a few samples.
pub const WARMUP: u32 = 8;
/// The smallest share of passes a pixel renders, so that a pixel whose noise was
/// underestimated keeps getting samples that show it.
pub const MIN_RATE: f32 = 1.0 / 16.0;
/// Pixels whose spread is at least this quantile of the image's render every pass: the
/// rate is relative to it, not to the largest spread, which one firefly could set.
const FULL_QUANTILE: f64 = 0.9;
/// Marks a skipped pixel in a pass buffer; rendered samples are always finite.
pub const SKIPPED: Rgb = Rgb::splat(f32::NAN);
/// What adaptive sampling holds per pixel at most: the spread's moments (12 bytes), the
/// rate and the plan's neighbourhood spread (4 each), and while planning the spreads and
/// their sorted copy (4 each).
pub const BYTES_PER_PIXEL: u64 = 28;
/// Pixels per chunk of the parallel sweeps.
const CHUNK: usize = 4096;

/// Running moments of one pixel's rendered luminance (Welford's update, which stays
/// accurate where the sums of squares would cancel).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Spread {
    count: u32,
    mean: f32,
    m2: f32,
}

impl Spread {
    fn push(&mut self, x: f32) {
        self.count += 1;
        let d = x - self.mean;
        self.mean += d / self.count as f32;
        self.m2 += d * (x - self.mean);
    }

    /// The sample standard deviation (0 with fewer than two samples).
    fn sigma(&self) -> f32 {
        if self.count < 2 {
            return 0.0;
        }
        (self.m2.max(0.0) / (self.count - 1) as f32).sqrt()
    }
}

/// The state of adaptive sampling over one film.
#[derive(Clone, Debug, PartialEq)]
pub struct Adaptive {
    width: usize,
    spreads: Vec<Spread>,
    /// Each pixel's probability of rendering in the next pass, in `[MIN_RATE, 1]`.
    rates: Vec<f32>,
    /// The neighbourhood spreads of the latest plan (kept to save an allocation a plan).
    scratch: Vec<f32>,
    /// The pass count at which the next plan is made.
    next_plan: u32,
}

impl Adaptive {
    /// Every pixel at rate 1, with no samples seen. Fails, rather than aborting, when the
    /// memory cannot be had.
    pub fn new(width: u32, height: u32) -> Result<Self, String> {
        let n = width as usize * height as usize;
        let fail = |_| format!("cannot allocate adaptive sampling for {width} x {height} pixels");
        let mut spreads = Vec::new();
        spreads.try_reserve_exact(n).map_err(fail)?;
        spreads.resize(n, Spread::default());
        let mut rates = Vec::new();
        rates.try_reserve_exact(n).map_err(fail)?;
        rates.resize(n, 1.0);
        let mut scratch = Vec::new();
        scratch.try_reserve_exact(n).map_err(fail)?;
        Ok(Self {
            width: width as usize,
            spreads,
            rates,
            scratch,
            next_plan: WARMUP,
        })
    }

    /// Each pixel's probability of rendering in the next pass, row-major.
    pub fn rates(&self) -> &[f32] {
        &self.rates
    }

    /// Turns a finished pass (rendered samples, [`SKIPPED`] where the plan skipped) into
    /// its unbiased contributions, given the film before the pass, and takes the rendered
    /// samples' luminance into each pixel's spread.
    pub fn settle(&mut self, pass: &mut [Rgb], film: &Film) {
        pass.par_chunks_mut(CHUNK)
            .zip(self.spreads.par_chunks_mut(CHUNK))
            .zip(self.rates.par_chunks(CHUNK))
            .enumerate()
            .for_each(|(c, ((pass, spreads), rates))| {
                for (i, ((sample, spread), &rate)) in
                    pass.iter_mut().zip(spreads).zip(rates).enumerate()
                {
                    if !sample.x.is_nan() {
                        spread.push(luminance(*sample));
                    }
                    *sample = contribution(*sample, rate, || film.mean(c * CHUNK + i));
                }
            });
    }

    /// Plans the next passes from every pass so far (`passes` of them): rates stay 1 during
    /// the warm-up, and are planned anew after it whenever the passes have grown by an
    /// eighth since the last plan. A pixel's spread changes little from pass to pass once
    /// it has a few samples, and each plan sweeps the whole image three times.
    pub fn plan(&mut self, passes: u32) {
        if passes < self.next_plan {
            return;
        }
        self.next_plan = passes + (passes / 8).max(1);
        self.neighbourhood_spreads();
        let full = self.quantile(FULL_QUANTILE);
        self.rates
            .par_iter_mut()
            .zip(self.scratch.par_iter())
            .for_each(|(rate, &spread)| *rate = rate_of(spread, full));
    }

    /// Each pixel's largest spread over its 3 x 3 neighbourhood (clipped at the image's
    /// border), into `scratch`.
    fn neighbourhood_spreads(&mut self) {
        let (w, n) = (self.width, self.spreads.len());
        let sigma: Vec<f32> = self.spreads.par_iter().map(Spread::sigma).collect();
        let h = n / w.max(1);
        self.scratch.clear();
        self.scratch.resize(n, 0.0);
        self.scratch
            .par_chunks_mut(w.max(1))
            .enumerate()
            .for_each(|(y, row)| {
                let rows = y.saturating_sub(1)..(y + 2).min(h);
                for (x, out) in row.iter_mut().enumerate() {
                    let cols = x.saturating_sub(1)..(x + 2).min(w);
                    *out = rows
                        .clone()
                        .flat_map(|r| &sigma[r * w + cols.start..r * w + cols.end])
                        .fold(0.0, |a: f32, &b| a.max(b));
                }
            });
    }

    /// The `q` quantile of the neighbourhood spreads.
    fn quantile(&self, q: f64) -> f32 {
        let mut sorted = self.scratch.clone();
        if sorted.is_empty() {
            return 0.0;
        }
        let k = ((sorted.len() - 1) as f64 * q) as usize;
        *sorted.select_nth_unstable_by(k, f32::total_cmp).1
    }
}

/// A pass's contribution at one pixel: the rendered `sample` weighed against the pixel's
/// mean before the pass (`mean`, asked only where needed) by the roulette's `rate`.
fn contribution(sample: Rgb, rate: f32, mean: impl FnOnce() -> Rgb) -> Rgb {
    if sample.x.is_nan() {
        return mean();
    }
    if rate >= 1.0 {
        return sample;
    }
    let m = mean();
    m + (sample - m) / rate
}

/// The rate of a pixel of neighbourhood spread `spread` where the image's reference
/// spread is `full`.
fn rate_of(spread: f32, full: f32) -> f32 {
    if full > 0.0 {
        (spread / full).clamp(MIN_RATE, 1.0)
    } else if spread > 0.0 {
        1.0
    } else {
        MIN_RATE
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_contribution_averages_to_the_sample_over_the_roulette() {
        // Rendered with probability q, contributing m + (L - m) / q, else m: the expectation
        // is L whatever m is, and a rate of 1 passes the sample through untouched.
        let (sample, mean) = (Rgb::new(3.0, 0.5, 1.0), Rgb::new(1.0, 2.0, 0.0));
        for rate in [0.0625, 0.3, 0.9] {
            let hit = contribution(sample, rate, || mean);
            let miss = contribution(SKIPPED, rate, || mean);
            let expected = hit * rate + miss * (1.0 - rate);
            assert!(
                (expected - sample).abs().max_element() < 1e-5,
                "{rate}: {expected}"
            );
        }
        assert_eq!(contribution(sample, 1.0, || panic!("not asked")), sample);
    }

    #[test]
    fn welford_matches_the_two_pass_spread() {
        let xs = [2.0f32, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0];
        let mut s = Spread::default();
        xs.iter().for_each(|&x| s.push(x));
        // Mean 5, squared deviations summing to 32: sample variance 32 / 7.
        assert!((s.sigma() - (32.0f32 / 7.0).sqrt()).abs() < 1e-6);
        assert_eq!(Spread::default().sigma(), 0.0);
    }

    /// An adaptive state over `w x h` pixels whose samples so far were `value(x, y, k)`.
    fn seen(w: u32, h: u32, passes: u32, value: impl Fn(usize, usize, u32) -> f32) -> Adaptive {
        let mut a = Adaptive::new(w, h).unwrap();
        for k in 0..passes {
            for (i, s) in a.spreads.iter_mut().enumerate() {
                s.push(value(i % w as usize, i / w as usize, k));
            }
        }
        a.plan(passes);
        a
    }

    #[test]
    fn noisy_pixels_and_their_neighbours_render_every_pass_and_flat_ones_the_least() {
        // A 20 x 20 image, flat but for a noisy 4 x 4 square at (8..12, 8..12): 16 noisy
        // pixels and their 20 neighbours are 9% of the image, under the tenth that renders
        // every pass, so the reference spread is the flat one, 0.
        let noisy = |x: usize, y: usize| (8..12).contains(&x) && (8..12).contains(&y);
        let a = seen(20, 20, WARMUP, |x, y, k| {
            if noisy(x, y) {
                (k % 2) as f32
            } else {
                0.5
            }
        });
        let rate = |x: usize, y: usize| a.rates()[y * 20 + x];
        assert_eq!((rate(8, 8), rate(7, 7), rate(12, 11)), (1.0, 1.0, 1.0));
        assert_eq!(
            (rate(0, 0), rate(6, 8), rate(13, 13)),
            (MIN_RATE, MIN_RATE, MIN_RATE)
        );
    }

    #[test]
    fn rates_follow_the_spread_below_the_top_tenth() {
        // Spreads growing along x: each column's rate is its spread over the 90% quantile's,
        // clamped to [MIN_RATE, 1], with the column to its right lending its spread.
        let a = seen(
            100,
            3,
            WARMUP,
            |x, _, k| if k % 2 == 0 { 0.0 } else { x as f32 },
        );
        let sigma = |x: usize| x as f32 * (8.0f32 / 4.0 / 7.0).sqrt();
        let full = sigma(90);
        for x in [0, 10, 40, 88, 89, 99] {
            let want = (sigma((x + 1).min(99)) / full).clamp(MIN_RATE, 1.0);
            assert!(
                (a.rates()[x] - want).abs() < 1e-5,
                "column {x}: {} vs {want}",
                a.rates()[x]
            );
        }
    }

    #[test]
    fn plans_are_made_as_the_passes_grow_by_an_eighth() {
        // Noisy everywhere but pixel 0 after 64 passes (so every pixel renders every pass);
        // then pixel 0 turns ten times noisier than the rest, which the plan at 65 passes
        // does not yet see and the one at 72 does (the others then render a seventh).
        let mut a = seen(
            4,
            4,
            64,
            |x, y, k| if x + y == 0 { 0.0 } else { (k % 2) as f32 },
        );
        a.plan(64);
        let noise_at_zero = |a: &mut Adaptive| {
            for k in 0..64 {
                a.spreads[0].push((k % 2) as f32 * 10.0);
            }
        };
        noise_at_zero(&mut a);
        let before = a.rates().to_vec();
        a.plan(65);
        assert_eq!(a.rates(), &before[..], "65 is under 64 + 64 / 8");
        a.plan(72);
        assert_ne!(a.rates(), &before[..]);
    }

    #[test]
    fn the_warmup_renders_every_pixel() {
        let a = seen(5, 5, WARMUP - 1, |x, _, k| (x as u32 * k) as f32);
        assert!(a.rates().iter().all(|&r| r == 1.0));
    }

    #[test]
    fn an_image_without_noise_renders_every_pixel_at_the_least_rate() {
        let a = seen(4, 4, WARMUP, |_, _, _| 0.25);
        assert!(a.rates().iter().all(|&r| r == MIN_RATE));
    }
}
