//! Adaptive sampling: how many samples each pass takes of each pixel, none to many, and
//! how a pass that skips pixels stays an unbiased estimate of every pixel.
//!
//! The first pass takes [`WARMUP`] samples of every pixel. After it, each pixel `p` has a
//! rate `q_p` for pass `k`, planned from the passes before `k`: proportional to the spread
//! (standard deviation) of the luminance of its rendered samples, the largest in its 3 x 3
//! neighbourhood, so that an edge's noisy side lends its rate to the side that has not
//! shown its noise yet. The rate is 1 at the image's mean spread, so a pass costs about
//! what a pass of every pixel does. Below 1 it is the probability that the pass renders
//! the pixel, and no pixel that has shown noise renders in less than [`MIN_RATE`] of the
//! passes ([`QUIET_RATE`] one that has shown none). Above 1 it is a whole number of
//! samples the pass takes of the pixel, up to [`MAX_RATE`]: a few pixels whose noise is
//! far above the rest's (the outline of a light in view, a caustic) would otherwise hold
//! most of the image's error long after the rest has converged. For a fixed cost this
//! spends samples as the image's squared error asks (`n_p ~ sigma_p` minimises the sum of
//! `sigma_p^2 / n_p`), which flat, converged regions ask little of. A pass's samples of
//! one pixel are averaged into one contribution, and their spread about their mean is
//! merged into the pixel's ([`Spread::merge`]), so the plan reads a single sample's
//! spread whatever the counts were.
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

/// Samples the first pass takes of every pixel, which the first plan reads: a spread needs
/// a few samples. Taken in one pass they weigh as one pass in the film's mean, where in
/// eight passes of one sample their error would stay in it long after a noisy pixel had
/// taken many samples a pass (the film weighs every pass alike, which keeps each pass
/// unbiased given the ones before and the error estimate honest).
pub const WARMUP: u32 = 8;
/// The smallest share of passes a pixel that has shown noise renders, so that a pixel whose
/// noise was underestimated keeps getting samples that show it. A rendered pixel's
/// deviation from its mean weighs `1 / rate` in the film: at 1/16 a flat wall beside the
/// demo's highlights showed single dark and bright pixels, each a deviation 16 times over.
pub const MIN_RATE: f32 = 1.0 / 4.0;
/// The share of passes a pixel renders whose neighbourhood has shown no noise at all (the
/// background, a surface every sample of which agreed so far).
pub const QUIET_RATE: f32 = 1.0 / 16.0;
/// The most samples a pass takes of one pixel, at 64 times the mean spread or more: a
/// bright outline's spread can be hundreds of times the rest's, and a pass of a small
/// image whose noise is all in a few pixels would otherwise take all its time there.
pub const MAX_RATE: f32 = 64.0;
/// Marks a skipped pixel in a pass buffer; rendered samples are always finite.
pub const SKIPPED: Rgb = Rgb::splat(f32::NAN);
/// What adaptive sampling holds per pixel at most: the spread's moments (12 bytes), the
/// rate, the plan's neighbourhood spread and the pass's spread (4 each), and while
/// planning the spreads (4).
pub const BYTES_PER_PIXEL: u64 = 28;
/// Pixels per chunk of the parallel sweeps.
const CHUNK: usize = 4096;

/// Running moments of one pixel's rendered luminance (Welford's update, which stays
/// accurate where the sums of squares would cancel).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Spread {
    count: u32,
    mean: f32,
    /// The sum of squared deviations from the mean.
    m2: f32,
}

impl Spread {
    /// Takes in one sample.
    pub fn push(&mut self, x: f32) {
        self.count += 1;
        let d = x - self.mean;
        self.mean += d / self.count as f32;
        self.m2 += d * (x - self.mean);
    }

    /// The sum of squared deviations of the samples from their mean.
    pub fn m2(&self) -> f32 {
        self.m2
    }

    /// Takes in `count` samples of mean `mean` and squared deviations `m2` about it, as if
    /// each had been pushed (Chan, Golub and LeVeque's pairwise update).
    fn merge(&mut self, count: u32, mean: f32, m2: f32) {
        let total = self.count + count;
        if total == 0 {
            return;
        }
        let d = mean - self.mean;
        let share = count as f32 / total as f32;
        self.mean += d * share;
        self.m2 += m2 + d * d * self.count as f32 * share;
        self.count = total;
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
    /// Each pixel's rate in the next pass (see the module's notes): `QUIET_RATE`, in
    /// `[MIN_RATE, 1]`, or a whole number up to `MAX_RATE`.
    rates: Vec<f32>,
    /// The spread of each pixel's samples in the pass being rendered: the sum of squared
    /// deviations of their luminance from their mean ([`Spread::m2`]).
    pass_m2: Vec<f32>,
    /// The neighbourhood spreads of the latest plan (kept to save an allocation a plan).
    scratch: Vec<f32>,
    /// The pass count at which the next plan is made.
    next_plan: u32,
}

impl Adaptive {
    /// Every pixel at [`WARMUP`] samples, with no samples seen. Fails, rather than
    /// aborting, when the memory cannot be had.
    pub fn new(width: u32, height: u32) -> Result<Self, String> {
        let n = width as usize * height as usize;
        let fail = |_| format!("cannot allocate adaptive sampling for {width} x {height} pixels");
        let mut spreads = Vec::new();
        spreads.try_reserve_exact(n).map_err(fail)?;
        spreads.resize(n, Spread::default());
        let mut rates = Vec::new();
        rates.try_reserve_exact(n).map_err(fail)?;
        rates.resize(n, WARMUP as f32);
        let mut scratch = Vec::new();
        scratch.try_reserve_exact(n).map_err(fail)?;
        let mut pass_m2 = Vec::new();
        pass_m2.try_reserve_exact(n).map_err(fail)?;
        pass_m2.resize(n, 0.0);
        Ok(Self {
            width: width as usize,
            spreads,
            rates,
            pass_m2,
            scratch,
            next_plan: 1,
        })
    }

    /// Each pixel's rate in the next pass, row-major.
    pub fn rates(&self) -> &[f32] {
        &self.rates
    }

    /// The next pass's rates, and where it writes each pixel's spread of its samples
    /// ([`Spread::m2`], 0 for one sample), row-major.
    pub fn plan_and_spreads(&mut self) -> (&[f32], &mut [f32]) {
        (&self.rates, &mut self.pass_m2)
    }

    /// Turns a finished pass (each rendered pixel's mean of its samples, [`SKIPPED`] where
    /// the plan skipped) into its unbiased contributions, given the film before the pass,
    /// and takes the rendered samples' luminance into each pixel's spread.
    pub fn settle(&mut self, pass: &mut [Rgb], film: &Film) {
        pass.par_chunks_mut(CHUNK)
            .zip(self.spreads.par_chunks_mut(CHUNK))
            .zip(self.rates.par_chunks(CHUNK))
            .zip(self.pass_m2.par_chunks(CHUNK))
            .enumerate()
            .for_each(|(c, (((pass, spreads), rates), m2s))| {
                for (i, (((sample, spread), &rate), &m2)) in
                    pass.iter_mut().zip(spreads).zip(rates).zip(m2s).enumerate()
                {
                    if !sample.x.is_nan() {
                        spread.merge(samples(rate), luminance(*sample), m2);
                    }
                    *sample = contribution(*sample, rate, || film.mean(c * CHUNK + i));
                }
            });
    }

    /// Plans the next passes from every pass so far (`passes` of them): first after the
    /// first pass, then anew whenever the passes have grown by an eighth since the last
    /// plan. A pixel's spread changes little from pass to pass once
    /// it has a few samples, and each plan sweeps the whole image three times.
    pub fn plan(&mut self, passes: u32) {
        if passes < self.next_plan {
            return;
        }
        self.next_plan = passes + (passes / 8).max(1);
        self.neighbourhood_spreads();
        let mean = self.mean_spread();
        self.rates
            .par_iter_mut()
            .zip(self.scratch.par_iter())
            .for_each(|(rate, &spread)| *rate = rate_of(spread, mean));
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

    /// The mean of the neighbourhood spreads.
    fn mean_spread(&self) -> f32 {
        let sum: f64 = self.scratch.par_iter().map(|&s| s as f64).sum();
        (sum / self.scratch.len().max(1) as f64) as f32
    }
}

/// The samples a pass takes of a pixel of rate `rate` where it renders it.
pub fn samples(rate: f32) -> u32 {
    rate.max(1.0) as u32
}

/// A pass's contribution at one pixel: the rendered `sample` (the mean of its samples)
/// weighed against the pixel's mean before the pass (`mean`, asked only where needed) by
/// the roulette's `rate`.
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

/// The rate of a pixel of neighbourhood spread `spread` where the image's mean is `mean`.
fn rate_of(spread: f32, mean: f32) -> f32 {
    if spread <= 0.0 || mean <= 0.0 {
        return QUIET_RATE;
    }
    let rate = spread / mean;
    match rate < 1.0 {
        true => rate.max(MIN_RATE),
        false => rate.floor().min(MAX_RATE),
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
    fn noisy_pixels_and_their_neighbours_take_the_flat_ones_samples() {
        // A 20 x 20 image, flat but for a noisy 4 x 4 square at (8..12, 8..12): the 16 noisy
        // pixels and their 20 neighbours are the only ones of spread above 0, all of one
        // spread, 400 / 36 = 11.1 times the image's mean. They take 11 samples a pass, the
        // flat ones, which have shown no noise, the quiet rate.
        let noisy = |x: usize, y: usize| (8..12).contains(&x) && (8..12).contains(&y);
        let a = seen(20, 20, WARMUP, |x, y, k| {
            if noisy(x, y) {
                (k % 2) as f32
            } else {
                0.5
            }
        });
        let rate = |x: usize, y: usize| a.rates()[y * 20 + x];
        assert_eq!((rate(8, 8), rate(7, 7), rate(12, 11)), (11.0, 11.0, 11.0));
        assert_eq!(
            (rate(0, 0), rate(6, 8), rate(13, 13)),
            (QUIET_RATE, QUIET_RATE, QUIET_RATE)
        );
    }

    #[test]
    fn rates_follow_the_spread_over_the_mean() {
        // Spreads growing along x, the column to the right lending its spread: column x has
        // sigma(x + 1) (the last, sigma(99)), whose mean is sigma(50.49). Below the mean a
        // column renders in that share of the passes (at least MIN_RATE); above it, it
        // takes the whole part of its ratio in samples.
        let a = seen(
            100,
            3,
            WARMUP,
            |x, _, k| if k % 2 == 0 { 0.0 } else { x as f32 },
        );
        let want = [
            (0, MIN_RATE),
            (10, MIN_RATE),
            (20, 21.0 / 50.49),
            (40, 41.0 / 50.49),
        ];
        for (x, want) in want.into_iter().chain([(50, 1.0), (88, 1.0), (99, 1.0)]) {
            assert!(
                (a.rates()[x] - want).abs() < 1e-5,
                "column {x}: {} vs {want}",
                a.rates()[x]
            );
        }
    }

    #[test]
    fn rates_are_shares_below_the_mean_and_whole_samples_above_it() {
        assert_eq!(rate_of(0.5, 1.0), 0.5);
        assert_eq!(
            (rate_of(0.01, 1.0), rate_of(0.2, 1.0)),
            (MIN_RATE, MIN_RATE)
        );
        assert_eq!((rate_of(1.0, 1.0), rate_of(10.9, 1.0)), (1.0, 10.0));
        assert_eq!(rate_of(1000.0, 1.0), MAX_RATE);
        assert_eq!(
            (rate_of(0.0, 0.0), rate_of(0.0, 1.0)),
            (QUIET_RATE, QUIET_RATE)
        );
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
    fn the_first_pass_takes_the_warmup_samples_of_every_pixel() {
        let mut a = Adaptive::new(5, 5).unwrap();
        a.plan(0);
        assert!(a.rates().iter().all(|&r| samples(r) == WARMUP));
    }

    #[test]
    fn merged_samples_spread_as_if_pushed_one_by_one() {
        // Three samples pushed, then five merged as their count, mean and squared
        // deviations: the same moments as all eight pushed (within f32 rounding).
        let xs = [2.0f32, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0];
        let mut all = Spread::default();
        xs.iter().for_each(|&x| all.push(x));
        let (mut merged, mut rest) = (Spread::default(), Spread::default());
        xs[..3].iter().for_each(|&x| merged.push(x));
        xs[3..].iter().for_each(|&x| rest.push(x));
        merged.merge(rest.count, rest.mean, rest.m2());
        assert_eq!(merged.count, 8);
        assert!((merged.mean - 5.0).abs() < 1e-6 && (merged.m2() - 32.0).abs() < 1e-4);
        assert!((merged.sigma() - all.sigma()).abs() < 1e-6);
        // Merging into nothing, or nothing into it, changes nothing.
        let mut empty = Spread::default();
        empty.merge(0, 0.0, 0.0);
        assert_eq!(empty, Spread::default());
    }

    #[test]
    fn an_image_without_noise_renders_every_pixel_at_the_quiet_rate() {
        let a = seen(4, 4, WARMUP, |_, _, _| 0.25);
        assert!(a.rates().iter().all(|&r| r == QUIET_RATE));
    }
}
