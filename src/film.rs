//! The progressive film: per-pixel sums of every pass, kept apart for even and odd passes,
//! resolved to linear means on demand; films of disjoint pass ranges add up exactly.
//!
//! The sums are fixed-point integers ([`Fixed`]: multiples of 2^-40, in `i128`), not
//! floats, for two reasons. Precision: after 2^26 samples of magnitude ~10 an `f32` running
//! sum can no longer absorb a new sample and the mean drifts by tens of percent, and even an
//! `f64` sum depends on the order of its terms. Exactness: integer addition is associative,
//! so a render split by pass ranges over several machines and merged ([`Film::absorb`])
//! holds the same sums, bit for bit, as one render of every pass. The price is a sample's
//! rounding to 2^-40 (9.1e-13, far under any output's precision) and a clamp of single
//! samples at 2^50 (1.1e15) per channel, which keeps any `u32` count of passes from
//! overflowing.
//!
//! The even/odd split gives an error estimate without a reference image: the halves are
//! independent estimates (the samplers give each half a pattern of its own), so half their
//! RMS difference estimates the RMSE of their mean. Halves go by the pass's index in the
//! render's whole pattern, so a film of passes 5..9 holds passes 6 and 8 as even. A film
//! of passes that follow one pattern of the whole target ([`Film::estimating`] false) has
//! halves that are not independent, and makes no estimate.

use crate::color::Rgb;
#[cfg(target_arch = "x86_64")]
use crate::simd::Avx2;
use glam::DVec3;
use rayon::prelude::*;

#[cfg(target_arch = "x86_64")]
mod avx2;

/// A fixed-point RGB sum: each channel in units of [`Fixed::QUANTUM`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Fixed(pub [i128; 3]);

impl Fixed {
    /// The unit of the sums: 2^-40 of a radiance unit.
    pub const QUANTUM: f64 = 1.0 / (1u64 << 40) as f64;
    /// The largest magnitude a single sample keeps, per channel: 2^50. Even 2^32 passes of
    /// it stay below 2^122 units, inside `i128`.
    pub const MAX_SAMPLE: f64 = (1u64 << 50) as f64;

    /// A sample, rounded to the nearest unit, ties away from zero (clamped to
    /// [`Self::MAX_SAMPLE`]; NaN to 0).
    pub fn of(c: Rgb) -> Self {
        Self([Self::unit(c.x), Self::unit(c.y), Self::unit(c.z)])
    }

    /// One channel of [`Fixed::of`].
    fn unit(v: f32) -> i128 {
        const EXACT_HALVES: f64 = (1u64 << 52) as f64;
        let units = (v as f64).clamp(-Self::MAX_SAMPLE, Self::MAX_SAMPLE) / Self::QUANTUM;
        // `f64::round` is a libm call on baseline x86-64 (a few percent of a cheap pass);
        // adding a half and truncating (one instruction, through i64) rounds the same way
        // wherever adding the half is exact, which it is below 2^52 units (an `f32`'s 24
        // bits and the half then span at most an `f64`'s 53). Above, the units are whole
        // already (and past i64 for the largest, hence i128). `as` maps NaN to 0.
        if units.abs() < EXACT_HALVES {
            (units + 0.5f64.copysign(units)) as i64 as i128
        } else {
            units as i128
        }
    }

    fn add(&mut self, other: Fixed) {
        for (a, b) in self.0.iter_mut().zip(other.0) {
            *a += b;
        }
    }

    /// The value in radiance units; see [`Fixed::units`].
    pub fn to_dvec3(self) -> DVec3 {
        let [r, g, b] = self.0.map(|v| Self::units(v) * Self::QUANTUM);
        DVec3::new(r, g, b)
    }

    /// The luminance of the value in radiance units, as [`crate::color::luminance`] weighs the channels,
    /// in `f64`.
    fn luminance(self) -> f64 {
        let [r, g, b] = self.0.map(Self::units);
        (0.2126 * r + 0.7152 * g + 0.0722 * b) * Self::QUANTUM
    }

    /// One channel's count of units, within 2 ulp of exact: two `i64`-sized conversions
    /// rather than one of the whole `i128`, which is a slow software routine. A count in
    /// `0..2^63` (nearly every sum) takes one instruction; it rounds as the two-part form
    /// does there, since that form's high part is then 0.
    #[inline(always)]
    fn units(v: i128) -> f64 {
        match i64::try_from(v) {
            Ok(small) if small >= 0 => small as f64,
            _ => {
                let (hi, lo) = ((v >> 64) as i64, v as u64);
                hi as f64 * 18_446_744_073_709_551_616.0 + lo as f64
            }
        }
    }
}

/// Accumulated samples of a `width x height` image, row-major, row 0 at the top.
#[derive(Clone, Debug, PartialEq)]
pub struct Film {
    width: u32,
    height: u32,
    /// The sums of the even passes, then of the odd ones.
    sums: [Vec<Fixed>; 2],
    /// Each sum's luminance, as [`Fixed::luminance`] gives it, in a film that estimates
    /// (empty in one that does not). A pass changes one half, and the estimate reads both:
    /// kept, the other half's is one `f64` to read, not three `i128` to convert.
    luminance: [Vec<f64>; 2],
    /// Passes held in each half.
    counts: [u32; 2],
    /// The index, in the render's whole pattern, of the next pass added.
    next: u32,
    /// Whether the halves are independent, so that their difference estimates the error.
    estimating: bool,
}

impl Film {
    /// An empty film whose first pass is pass 0. Fails, rather than aborting, when the
    /// memory cannot be had.
    pub fn new(width: u32, height: u32) -> Result<Self, String> {
        Self::starting_at(width, height, 0)
    }

    /// An empty film whose first pass is pass `first` of the render's pattern.
    pub fn starting_at(width: u32, height: u32, first: u32) -> Result<Self, String> {
        let n = width as usize * height as usize;
        let zeros = || zeros(n).map_err(|e| format!("{e} for a film of {width} x {height} pixels"));
        Self {
            width,
            height,
            sums: [zeros()?, zeros()?],
            luminance: [Vec::new(), Vec::new()],
            counts: [0, 0],
            next: first,
            estimating: false,
        }
        .estimating(true)
    }

    /// A film of given sums (a film file's), checked for size.
    pub fn from_sums(
        (width, height): (u32, u32),
        sums: [Vec<Fixed>; 2],
        counts: [u32; 2],
        next: u32,
    ) -> Result<Self, String> {
        let n = width as usize * height as usize;
        if sums.iter().any(|s| s.len() != n) {
            return Err(format!(
                "a film of {width} x {height} needs {n} sums per half"
            ));
        }
        Self {
            width,
            height,
            sums,
            luminance: [Vec::new(), Vec::new()],
            counts,
            next,
            estimating: false,
        }
        .estimating(true)
    }

    /// This film, estimating its error from its halves (the default) only if `on`: a film
    /// of passes that follow one pattern of the whole target
    /// ([`crate::sampling::SamplerSetup::whole`]) has halves that are not independent, and
    /// their difference would be no estimate of the error. Fails where the memory the
    /// estimate keeps (an `f64` per sum) cannot be had.
    pub fn estimating(mut self, on: bool) -> Result<Self, String> {
        self.estimating = on;
        if !on {
            self.luminance = [Vec::new(), Vec::new()];
            return Ok(self);
        }
        for (sums, luminance) in self.sums.iter().zip(&mut self.luminance) {
            if luminance.len() != sums.len() {
                *luminance = zeros(sums.len()).map_err(|e| format!("{e} for a film's estimate"))?;
                sums.par_iter()
                    .zip(luminance.par_iter_mut())
                    .for_each(|(s, l)| *l = s.luminance());
            }
        }
        Ok(self)
    }

    /// Whether the film estimates its error ([`Film::estimating`]).
    pub fn is_estimating(&self) -> bool {
        self.estimating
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
        self.counts[0] + self.counts[1]
    }

    /// Passes held in the even half, then in the odd.
    pub fn half_passes(&self) -> [u32; 2] {
        self.counts
    }

    /// The index, in the render's whole pattern, of the next pass [`Film::add_pass`] takes.
    pub fn next_pass(&self) -> u32 {
        self.next
    }

    /// The sums of the even passes, then of the odd, row-major.
    pub fn sums(&self) -> [&[Fixed]; 2] {
        [&self.sums[0], &self.sums[1]]
    }

    /// Adds pass [`Film::next_pass`]: one sample per pixel, row-major; and returns the
    /// image-wide sums of the error estimate after it, gathered in the same sweep, or
    /// `None` from a film that makes no estimate ([`Film::estimating`]), which then reads
    /// neither the other half nor any luminance.
    pub fn add_pass(&mut self, samples: &[Rgb]) -> Option<Moments> {
        assert_eq!(
            samples.len(),
            self.sums[0].len(),
            "a pass covers every pixel"
        );
        let half = (self.next % 2) as usize;
        self.counts[half] += 1;
        self.next += 1;
        let kernel = Kernel::of(self.counts, self.estimating);
        let mine = &mut self.sums[half];
        if !self.estimating {
            let chunks = mine.par_chunks_mut(CHUNK).zip(samples.par_chunks(CHUNK));
            chunks.for_each(|(sums, samples)| add_samples(sums, samples));
            return None;
        }
        let [luminance, other_luminance] = pick(&mut self.luminance, half);
        // Each pixel on its own, and each chunk's moments summed in order, so any split over
        // threads gives the same sums and the same estimate. A pixel's moments are taken as
        // its sample is added, while its sum is at hand.
        let parts: Vec<[f64; 2]> = mine
            .par_chunks_mut(CHUNK)
            .zip(luminance.par_chunks_mut(CHUNK))
            .zip(samples.par_chunks(CHUNK))
            .zip(other_luminance.par_chunks(CHUNK))
            .map(|(((sums, luminance), samples), other)| {
                let samples = FixedSamples::new(samples);
                let each = sums.iter_mut().zip(luminance).zip(samples).zip(other);
                kernel.chunk(each.map(|(((sum, luminance), sample), other)| {
                    sum.add(sample);
                    *luminance = sum.luminance();
                    match half {
                        0 => (*luminance, *other),
                        _ => (*other, *luminance),
                    }
                }))
            })
            .collect();
        Some(kernel.total(&parts, samples.len()))
    }

    /// The image-wide sums of the error estimate, as [`Film::add_pass`] returns them.
    pub fn moments(&self) -> Moments {
        let kernel = Kernel::of(self.counts, self.estimating);
        let parts = if self.estimating {
            kernel.chunks(&self.luminance, |&l| l)
        } else {
            kernel.chunks(&self.sums, |s| s.luminance())
        };
        kernel.total(&parts, self.sums[0].len())
    }

    /// Adds the passes of `other`, a film of the same size and of other passes of the same
    /// render; the sums are exact, so the order of the parts does not matter.
    pub fn absorb(&mut self, other: &Film) -> Result<(), String> {
        if (other.width, other.height) != (self.width, self.height) {
            return Err(format!(
                "a film of {} x {} cannot be added to one of {} x {}",
                other.width, other.height, self.width, self.height
            ));
        }
        if other.estimating != self.estimating {
            return Err("a film of independent halves and one of a whole pattern are not parts of one render".into());
        }
        let halves = self.sums.iter_mut().zip(&other.sums);
        for ((mine, theirs), luminance) in halves.zip(&mut self.luminance) {
            for (a, b) in mine.iter_mut().zip(theirs) {
                a.add(*b);
            }
            // Empty where the film does not estimate.
            for (l, sum) in luminance.iter_mut().zip(mine.iter()) {
                *l = sum.luminance();
            }
        }
        self.counts = [0, 1].map(|h| self.counts[h] + other.counts[h]);
        self.next = self.next.max(other.next);
        Ok(())
    }

    /// The mean of every pass per pixel, linear radiance (black before the first pass).
    pub fn resolve(&self) -> Vec<Rgb> {
        (0..self.sums[0].len()).map(|i| self.mean(i)).collect()
    }

    /// The mean of every pass at pixel `index` (row-major), linear radiance: one pixel of
    /// [`Film::resolve`].
    pub fn mean(&self, index: usize) -> Rgb {
        let mut s = self.sums[0][index];
        s.add(self.sums[1][index]);
        (s.to_dvec3() * (1.0 / self.passes().max(1) as f64)).as_vec3()
    }

    /// The RMS of the resolved luminance over all pixels: the scale an error is relative to.
    pub fn rms_luminance(&self) -> f64 {
        self.moments().rms_luminance()
    }

    /// Estimated RMS error of the resolved luminance, from the even/odd half difference;
    /// `None` until each half holds a pass.
    pub fn estimated_rmse(&self) -> Option<f64> {
        self.moments().estimated_rmse()
    }

    /// Each pixel's own estimate of its error (the same estimate from one pixel: noisy, but
    /// its square is unbiased), row-major; empty until each half holds a pass.
    pub fn pixel_errors(&self) -> Vec<f32> {
        let kernel = Kernel::of(self.counts, self.estimating);
        if kernel.error_ratio.is_none() {
            return Vec::new();
        }
        let [even, odd] = &self.luminance;
        even.iter()
            .zip(odd)
            .map(|(&e, &o)| kernel.pixel(e, o)[1].sqrt() as f32)
            .collect()
    }
}

/// Pixels per chunk of the film's sweeps: chunks are summed on their own, then in order.
const CHUNK: usize = 4096;

/// A vector of `n` zeros, or an error (not an abort) where the memory cannot be had.
fn zeros<T: Clone + Default>(n: usize) -> Result<Vec<T>, String> {
    let mut v = Vec::new();
    v.try_reserve_exact(n)
        .map_err(|_| format!("cannot allocate {n} values"))?;
    v.resize(n, T::default());
    Ok(v)
}

/// Half `half` of a pair (mutable) and the other half.
fn pick<T>(pair: &mut [T; 2], half: usize) -> [&mut T; 2] {
    let [even, odd] = pair;
    match half {
        0 => [even, odd],
        _ => [odd, even],
    }
}

/// Adds each of a pass's samples to its pixel's sum.
fn add_samples(sums: &mut [Fixed], samples: &[Rgb]) {
    for (sum, s) in sums.iter_mut().zip(FixedSamples::new(samples)) {
        sum.add(s);
    }
}

/// Pixels whose units [`FixedSamples`] works out at a time.
#[cfg(target_arch = "x86_64")]
const RUN: usize = 64;

/// A pass's samples, each as [`Fixed::of`] gives it: worked out a run of pixels at a time
/// by the AVX2 kernel where the CPU has it (`film/avx2.rs`), where one channel at a time
/// each was a chain of conversions and a branch.
struct FixedSamples<'a> {
    samples: &'a [Rgb],
    /// The next sample's index.
    at: usize,
    /// The units of the run of samples from `at` rounded down to [`RUN`], where the kernel
    /// runs: each channel's, or [`avx2::SLOW`] where it is [`Fixed::unit`]'s to do.
    #[cfg(target_arch = "x86_64")]
    units: Option<(Avx2, [i64; 3 * RUN])>,
}

impl<'a> FixedSamples<'a> {
    fn new(samples: &'a [Rgb]) -> Self {
        Self {
            samples,
            at: 0,
            #[cfg(target_arch = "x86_64")]
            units: Avx2::detect().map(|avx| (avx, [0; 3 * RUN])),
        }
    }
}

#[cfg(target_arch = "x86_64")]
impl FixedSamples<'_> {
    /// The units of the run of `samples` from `first`, into `units`.
    #[inline(never)]
    fn refill(samples: &[Rgb], first: usize, avx: Avx2, units: &mut [i64; 3 * RUN]) {
        let run = &samples[first..];
        let run: &[f32] = bytemuck::cast_slice(&run[..run.len().min(RUN)]);
        avx2::units(avx, run, &mut units[..run.len()]);
    }
}

impl Iterator for FixedSamples<'_> {
    type Item = Fixed;

    // Inlined into the sweeps: called, it was most of the time the kernel saved.
    #[inline(always)]
    fn next(&mut self) -> Option<Fixed> {
        let sample = *self.samples.get(self.at)?;
        self.at += 1;
        #[cfg(target_arch = "x86_64")]
        if let Some((avx, units)) = &mut self.units {
            let i = (self.at - 1) % RUN;
            if i == 0 {
                Self::refill(self.samples, self.at - 1, *avx, units);
            }
            let unit = |c: usize| match units[3 * i + c] {
                avx2::SLOW => Fixed::unit(sample[c]),
                u => u as i128,
            };
            return Some(Fixed([unit(0), unit(1), unit(2)]));
        }
        Some(Fixed::of(sample))
    }
}

/// The image-wide sums behind the error estimate: of each pixel's squared resolved
/// luminance, and of each pixel's squared error estimate (none until each half holds a
/// pass).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Moments {
    squared_luminance: f64,
    squared_error: Option<f64>,
    pixels: usize,
}

impl Moments {
    /// The RMS of the resolved luminance: the scale an error is relative to.
    pub fn rms_luminance(&self) -> f64 {
        (self.squared_luminance / self.pixels.max(1) as f64).sqrt()
    }

    /// The estimated RMS error of the resolved luminance.
    pub fn estimated_rmse(&self) -> Option<f64> {
        self.squared_error
            .map(|e| (e / self.pixels.max(1) as f64).sqrt())
    }
}

/// What each pixel's share of the [`Moments`] needs from the pass counts.
#[derive(Clone, Copy)]
struct Kernel {
    /// One over the passes in each half (one over 1 for an empty half).
    inv_counts: [f64; 2],
    /// One over all passes.
    inv_total: f64,
    /// Var(mean of all) / Var(even - odd), with both halves holding passes.
    error_ratio: Option<f64>,
}

impl Kernel {
    /// The kernel of halves of `counts` passes, estimating the error only if `estimating`.
    fn of(counts: [u32; 2], estimating: bool) -> Self {
        let [ne, no] = counts.map(f64::from);
        // Var(even - odd) = s2/ne + s2/no; Var(mean of all) = s2/(ne + no).
        let error_ratio =
            (estimating && !counts.contains(&0)).then(|| (1.0 / (ne + no)) / (1.0 / ne + 1.0 / no));
        Self {
            inv_counts: [1.0 / ne.max(1.0), 1.0 / no.max(1.0)],
            inv_total: 1.0 / (ne + no).max(1.0),
            error_ratio,
        }
    }

    /// A pixel's squared resolved luminance and squared half difference of luminance
    /// scaled to the variance of the mean of all passes (0 without both halves), from the
    /// luminance of its even and odd sums (luminance is linear: each half's sum is weighed
    /// once, in f64).
    // Inlined: returned from a call, the pair was stored as two halves and reloaded
    // whole, which stalls store forwarding.
    #[inline(always)]
    fn pixel(&self, e: f64, o: f64) -> [f64; 2] {
        let l = (e + o) * self.inv_total;
        let error = self.error_ratio.map_or(0.0, |ratio| {
            let d = e * self.inv_counts[0] - o * self.inv_counts[1];
            d * d * ratio
        });
        [l * l, error]
    }

    /// The two sums over a chunk of pixels' (even, odd) luminance, in order.
    #[inline(always)]
    fn chunk(&self, pixels: impl Iterator<Item = (f64, f64)>) -> [f64; 2] {
        pixels.fold([0.0; 2], |acc, (e, o)| {
            let [l, err] = self.pixel(e, o);
            [acc[0] + l, acc[1] + err]
        })
    }

    /// [`Self::chunk`] of each chunk of the halves `[even, odd]`, whose pixels' luminance
    /// `luminance` gives.
    fn chunks<T: Sync>(
        &self,
        [even, odd]: &[Vec<T>; 2],
        luminance: impl Fn(&T) -> f64 + Sync,
    ) -> Vec<[f64; 2]> {
        let pairs = even.par_chunks(CHUNK).zip(odd.par_chunks(CHUNK));
        pairs
            .map(|(even, odd)| {
                self.chunk(
                    even.iter()
                        .zip(odd)
                        .map(|(e, o)| (luminance(e), luminance(o))),
                )
            })
            .collect()
    }

    /// The chunks' sums, added in order, over `pixels` pixels.
    fn total(&self, parts: &[[f64; 2]], pixels: usize) -> Moments {
        let [l, e] = parts
            .iter()
            .fold([0.0; 2], |acc, p| [acc[0] + p[0], acc[1] + p[1]]);
        Moments {
            squared_luminance: l,
            squared_error: self.error_ratio.map(|_| e),
            pixels,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sampling::rng::{hash_with, unit_f32};

    #[test]
    fn mean_of_2_pow_26_samples_does_not_drift() {
        // Samples uniform in [0, 20): fixed-point sums stay within 1e-6 of the exact mean, where a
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

    /// Samples spread over 30 orders of magnitude, as fireflies beside shadows give.
    fn wild_pass(pass: u64, n: u64) -> Vec<Rgb> {
        (0..n)
            .map(|p| {
                let u = unit_f32(hash_with(pass * 977 + p, 1));
                Rgb::new(10f32.powf(30.0 * u - 15.0), u, 1.0 - u)
            })
            .collect()
    }

    #[test]
    fn films_of_pass_ranges_add_up_to_one_film_bit_for_bit() {
        // 24 passes in one film against parts 0..5, 5..6, 6..17, 17..24 absorbed in a
        // scrambled order: equal sums, means and estimate. f64 sums of the same samples
        // in the two groupings differ in the last bits, the reason the sums are integers.
        let (w, h) = (8, 4);
        let passes: Vec<Vec<Rgb>> = (0..24).map(|p| wild_pass(p, w * h)).collect();
        let mut whole = Film::new(w as u32, h as u32).unwrap();
        for p in &passes {
            whole.add_pass(p);
        }
        let part = |a: usize, b: usize| {
            let mut f = Film::starting_at(w as u32, h as u32, a as u32).unwrap();
            for p in &passes[a..b] {
                f.add_pass(p);
            }
            f
        };
        let parts = [part(17, 24), part(0, 5), part(6, 17), part(5, 6)];
        let mut merged = parts[0].clone();
        for p in &parts[1..] {
            merged.absorb(p).unwrap();
        }
        assert_eq!(merged, whole);
        assert_eq!(merged.half_passes(), [12, 12]);
        assert_eq!(merged.resolve(), whole.resolve());
        assert_eq!(merged.estimated_rmse(), whole.estimated_rmse());
        let f64_sum = |px: usize, r: std::ops::Range<usize>| {
            r.fold(0.0f64, |s, p| s + passes[p][px].x as f64)
        };
        let differ = (0..w * h)
            .map(|px| px as usize)
            .filter(|&px| {
                let grouped: f64 = [17..24, 0..5, 6..17, 5..6]
                    .into_iter()
                    .map(|r| f64_sum(px, r))
                    .sum();
                f64_sum(px, 0..24) != grouped
            })
            .count();
        assert!(differ > 0, "f64 sums would have differed somewhere");
    }

    /// Whether the film keeps each sum's own luminance, bit for bit (none if it does not
    /// estimate).
    fn keeps_the_sums_luminance(f: &Film) -> bool {
        let fresh = |h: usize| -> Vec<u64> {
            let l = f.sums[h].iter().map(|s| s.luminance().to_bits());
            l.take(if f.estimating { usize::MAX } else { 0 }).collect()
        };
        (0..2).all(|h| f.luminance[h].iter().map(|l| l.to_bits()).eq(fresh(h)))
    }

    #[test]
    fn the_kept_luminance_follows_the_sums_through_every_change() {
        // The estimate reads the luminance kept beside the sums, never the sums: a stale
        // value anywhere would change it. Samples over 30 orders of magnitude reach sums
        // past 2^63 units, where the luminance takes the two-part conversion.
        let (w, h) = (6u32, 5u32);
        let pass = |p: u64| wild_pass(p, (w * h) as u64);
        let mut f = Film::new(w, h).unwrap();
        assert!(keeps_the_sums_luminance(&f), "zeros");
        for p in 0..7 {
            let moments = f.add_pass(&pass(p));
            assert!(keeps_the_sums_luminance(&f), "after pass {p}");
            assert_eq!(moments, Some(f.moments()));
        }
        let mut part = Film::starting_at(w, h, 7).unwrap();
        part.add_pass(&pass(7));
        f.absorb(&part).unwrap();
        assert!(keeps_the_sums_luminance(&f), "after absorbing");
        let [even, odd] = f.sums().map(<[Fixed]>::to_vec);
        let read = Film::from_sums((w, h), [even, odd], f.half_passes(), 8).unwrap();
        assert!(keeps_the_sums_luminance(&read), "from sums");
        assert_eq!(read.moments(), f.moments());
        let off = f.clone().estimating(false).unwrap();
        assert!(off.luminance.iter().all(Vec::is_empty) && keeps_the_sums_luminance(&off));
        let on = off.estimating(true).unwrap();
        assert!(keeps_the_sums_luminance(&on), "turned on again");
        assert_eq!(
            (on.moments(), on.pixel_errors()),
            (f.moments(), f.pixel_errors())
        );
        let big = f.sums[0].iter().flat_map(|s| s.0).any(|v| v >= 1 << 63);
        assert!(big, "some sum takes the two-part conversion");
    }

    #[test]
    fn a_film_of_a_whole_pattern_resolves_alike_and_estimates_nothing() {
        // The same passes into a film of halves and one of a whole pattern: the same sums
        // and image; the first estimates its error, the other has none, not even per
        // pixel, and the two are not parts of one render.
        let pass = |k: u32| [Rgb::splat(k as f32), Rgb::splat(1.0 + (k % 3) as f32)];
        let mut split = Film::new(2, 1).unwrap();
        let mut whole = Film::new(2, 1).unwrap().estimating(false).unwrap();
        for k in 0..6 {
            split.add_pass(&pass(k));
            assert_eq!(whole.add_pass(&pass(k)), None);
        }
        assert_eq!(split.resolve(), whole.resolve());
        assert_eq!(split.rms_luminance(), whole.rms_luminance());
        assert!(split.estimated_rmse().is_some() && !split.pixel_errors().is_empty());
        assert_eq!(whole.estimated_rmse(), None);
        assert!(whole.pixel_errors().is_empty());
        assert!(!whole.is_estimating() && split.is_estimating());
        assert!(split.absorb(&whole).is_err() && whole.absorb(&split).is_err());
    }

    #[test]
    fn a_part_sorts_its_passes_into_halves_by_their_index_in_the_render() {
        // Passes 5, 6, 7: 6 is even, 5 and 7 odd.
        let mut f = Film::starting_at(1, 1, 5).unwrap();
        for v in [1.0, 2.0, 3.0] {
            f.add_pass(&[Rgb::splat(v)]);
        }
        assert_eq!((f.half_passes(), f.next_pass()), ([1, 2], 8));
        assert_eq!(f.sums()[0][0].to_dvec3(), DVec3::splat(2.0));
        assert_eq!(f.sums()[1][0].to_dvec3(), DVec3::splat(4.0));
        assert!(Film::new(2, 1).unwrap().absorb(&f).is_err(), "another size");
    }

    #[test]
    fn fixed_point_rounds_to_its_quantum_and_clamps_only_absurd_samples() {
        let v = |x: f32| Fixed::of(Rgb::splat(x)).to_dvec3().x;
        assert_eq!(v(1.0), 1.0);
        assert_eq!(v(1e-13), 0.0, "below half of 2^-40 = 9.1e-13");
        assert_eq!(v(1e-12), Fixed::QUANTUM);
        assert!((v(123.456) / 123.456f32 as f64 - 1.0).abs() < 1e-14);
        assert_eq!(v(1e20), Fixed::MAX_SAMPLE);
        assert_eq!(v(f32::NAN), 0.0);
        // 2^32 passes of the largest sample stay inside i128.
        let big = Fixed::of(Rgb::splat(1e30)).0[0];
        assert!(big.checked_mul(1 << 32).is_some());
    }

    /// The fast rounding must be `f64::round`'s, bit for bit, or films made before and
    /// after it would not merge: checked on every power of two's neighbourhood, the ties
    /// and the boundary where the fast path ends.
    #[test]
    fn fixed_point_rounding_is_round_half_away_from_zero() {
        let reference = |v: f32| {
            let units = (v as f64).clamp(-Fixed::MAX_SAMPLE, Fixed::MAX_SAMPLE) / Fixed::QUANTUM;
            units.round() as i128
        };
        let mut values = vec![0.0f32, -0.0, f32::MIN_POSITIVE, 1e-45];
        for e in -149..128 {
            let p = 2f32.powi(e);
            for k in 0..8u32 {
                let near = f32::from_bits(p.to_bits().wrapping_add(k).wrapping_sub(4));
                values.extend([near, -near]);
            }
        }
        // Ties: odd multiples of half a quantum, and the fast path's upper end, 2^12.
        for n in [1u32, 3, 5, 4095, 1 << 23] {
            let tie = (n as f64 * 0.5 * Fixed::QUANTUM) as f32;
            values.extend([tie, -tie]);
        }
        values.extend([4096.0, -4096.0, 4_095.999_8, 8_191.999]);
        for v in values.into_iter().filter(|v| v.is_finite()) {
            assert_eq!(Fixed::of(Rgb::splat(v)).0[0], reference(v), "{v:e}");
        }
    }

    /// The one-instruction conversion of a count in `0..2^63` gives what the two-part form
    /// gives, so resolved images are unchanged by it: at the edges of the range, where
    /// `f64` rounds (odd counts past 2^53), and past it.
    #[test]
    fn the_short_conversion_of_a_count_agrees_with_the_two_part_one() {
        let two_part = |v: i128| {
            let (hi, lo) = ((v >> 64) as i64, v as u64);
            hi as f64 * 18_446_744_073_709_551_616.0 + lo as f64
        };
        let big = 1i128 << 63;
        for v in [
            0,
            1,
            (1 << 53) + 1,
            (1 << 60) + 3,
            big - 1,
            big,
            big + 1,
            -1,
            -big,
            1 << 100,
        ] {
            assert_eq!(Fixed::units(v).to_bits(), two_part(v).to_bits(), "{v}");
        }
        let c = Fixed::of(Rgb::new(0.25, 2.0, 7.5));
        let exact = 0.2126 * 0.25 + 0.7152 * 2.0 + 0.0722 * 7.5;
        assert!((c.luminance() - exact).abs() < 1e-12, "{}", c.luminance());
    }

    #[test]
    fn refuses_impossible_allocations() {
        assert!(Film::new(u32::MAX, u32::MAX).is_err());
    }

    #[test]
    fn the_moments_of_a_pass_are_the_films_whatever_the_threads() {
        // 150 x 100 pixels: four chunks, so the chunked sums are summed in order across
        // them; a one-thread and a two-thread pool must agree bit for bit, and so must the
        // moments gathered while adding and those of a later sweep.
        let (w, h) = (150, 100);
        let passes: Vec<Vec<Rgb>> = (0..5).map(|p| wild_pass(p, w * h)).collect();
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                let mut film = Film::new(w as u32, h as u32).unwrap();
                let moments: Vec<Moments> =
                    passes.iter().map(|p| film.add_pass(p).unwrap()).collect();
                assert_eq!(moments.last(), Some(&film.moments()));
                moments
            })
        };
        let one = run(1);
        assert_eq!(one, run(2));
        assert_eq!(one[0].estimated_rmse(), None, "no estimate from one pass");
        assert!(one[1].estimated_rmse().unwrap() > 0.0);
        assert!(one[4].rms_luminance() > 0.0);
    }
}
