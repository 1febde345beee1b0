//! Rendering sessions: a scene with its hierarchy and film, advanced one pass at a time on
//! the rayon pool, cancellable between rows. The hierarchy is shared (`Arc`), so a session
//! restarted with new shading settings over the same geometry does not rebuild it.
//!
//! Each pass is computed into a buffer of its own and added to the film only when every row
//! is done, so a cancelled pass leaves no trace, and every pixel's value depends only on
//! (seed, pixel, pass), and when sampling adaptively on the film before the pass, which
//! plans which pixels it renders ([`crate::adaptive`]): any thread count gives the same
//! film bit for bit.
//!
//! Every finished pass is recorded in the session's [`History`] (its time, rays by kind,
//! and the error estimate after it), which the CLI's report, `penumbra chart` and the
//! previewer all read.

use crate::adaptive::{self, Adaptive, Spread};
use crate::bvh::{Bvh, PACKET};
use crate::camera::{Camera, CameraSamples};
use crate::color::{luminance, Rgb};
use crate::film::Film;
use crate::integrator::{self, Integrator, RayCounts, DIM_LENS, DIM_PIXEL, DIM_TIME};
use crate::sampling::{Effect, PassSampler, PixelSampler, SamplerPacket, SamplerSetup};
use crate::scene::{RenderSettings, Scene};
use arrayvec::ArrayVec;
use rayon::prelude::*;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

/// What one finished pass cost, and where the image stood after it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PassStats {
    /// Index of the pass in the scene's pattern (0-based).
    pub pass: u32,
    /// Rays it traced.
    pub rays: RayCounts,
    /// Wall time it took.
    pub time: Duration,
    /// Wall time of the session's passes up to and including this one.
    pub elapsed: Duration,
    /// The film's estimated RMSE after it ([`Film::estimated_rmse`]; none after the first).
    pub estimated_rmse: Option<f64>,
}

/// The record of a session's passes, shared between the session that appends to it and the
/// readers that chart or report it (the previewer reads it on its own thread).
///
/// Every pass is kept up to [`History::CAP`] records; past that, every other record is
/// dropped and only every second pass recorded from then on (then every fourth, ...), so a
/// render of millions of passes holds at most `CAP` records, still spread over all of it.
#[derive(Clone, Debug, Default)]
pub struct History(Arc<Mutex<Records>>);

#[derive(Debug, Default)]
struct Records {
    list: Vec<PassStats>,
    /// Only passes that are multiples of this are recorded; a power of two, 0 = 1.
    stride: u32,
}

impl History {
    /// The most records kept.
    pub const CAP: usize = 1 << 16;

    fn lock(&self) -> MutexGuard<'_, Records> {
        // Records are plain values: one left by a panicking thread is still whole.
        self.0.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn push(&self, stats: PassStats) {
        let mut r = self.lock();
        let stride = r.stride.max(1);
        if !stats.pass.is_multiple_of(stride) {
            return;
        }
        r.list.push(stats);
        if r.list.len() > Self::CAP {
            let wider = stride * 2;
            r.list.retain(|s| s.pass.is_multiple_of(wider));
            r.stride = wider;
        }
    }

    /// A copy of the records, oldest first.
    pub fn records(&self) -> Vec<PassStats> {
        self.lock().list.clone()
    }

    /// The newest record.
    pub fn last(&self) -> Option<PassStats> {
        self.lock().list.last().copied()
    }

    /// How many records there are.
    pub fn len(&self) -> usize {
        self.lock().list.len()
    }

    /// Whether nothing is recorded yet.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Totals over the passes of a session.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SessionStats {
    /// Passes completed.
    pub passes: u32,
    /// Rays traced in them.
    pub rays: RayCounts,
    /// Wall time spent in them.
    pub time: Duration,
}

impl SessionStats {
    /// Rays per second of wall time.
    pub fn rays_per_second(&self) -> f64 {
        self.rays.total() as f64 / self.time.as_secs_f64().max(1e-9)
    }

    /// Passes per second of wall time.
    pub fn passes_per_second(&self) -> f64 {
        self.passes as f64 / self.time.as_secs_f64().max(1e-9)
    }
}

/// A scene being rendered progressively.
pub struct RenderSession {
    scene: Scene,
    bvh: Arc<Bvh>,
    film: Film,
    pass_buffer: Vec<Rgb>,
    sampler: SamplerSetup,
    /// Whether rays need a time sample: the shutter is open and something moves.
    sample_time: bool,
    /// Which pixels the next pass renders, for a scene that samples adaptively.
    adaptive: Option<Adaptive>,
    stats: SessionStats,
    history: History,
    /// The film's estimate after the newest pass, computed once per pass.
    estimate: Option<f64>,
    /// That estimate over the image's RMS luminance.
    relative_error: Option<f64>,
    /// Stop once the relative error is at most this (a fraction), beside the target.
    error_goal: Option<f64>,
    /// The elapsed time of the pass that first met the goal.
    goal_reached: Option<Duration>,
}

impl RenderSession {
    /// Builds the hierarchy and an empty film for `scene` at its settings' size.
    pub fn new(scene: Scene) -> Result<Self, String> {
        let bvh = Arc::new(Bvh::build(&scene.primitives, scene.camera.shutter));
        Self::with_bvh(scene, bvh)
    }

    /// A session over a hierarchy already built from `scene.primitives`.
    pub fn with_bvh(scene: Scene, bvh: Arc<Bvh>) -> Result<Self, String> {
        Self::from_pass(scene, bvh, 0)
    }

    /// A session whose first pass is pass `first` of the scene's pattern: one part of a
    /// render split by pass ranges, which renders exactly the passes a whole render would.
    pub fn from_pass(scene: Scene, bvh: Arc<Bvh>, first: u32) -> Result<Self, String> {
        let s = scene.settings;
        RenderSettings::check_size(s.width, s.height)?;
        if s.adaptive && !s.error_estimate {
            return Err("adaptive sampling plans by the error estimate, which error_estimate = false turns off".into());
        }
        let film = Film::starting_at(s.width, s.height, first)?.estimating(s.error_estimate)?;
        let mut pass_buffer = Vec::new();
        pass_buffer
            .try_reserve_exact(film.width() as usize * film.height() as usize)
            .map_err(|_| "cannot allocate the pass buffer".to_string())?;
        pass_buffer.resize(pass_buffer.capacity(), Rgb::ZERO);
        let adaptive = s
            .adaptive
            .then(|| Adaptive::new(s.width, s.height))
            .transpose()?;
        Ok(Self {
            adaptive,
            sampler: match s.error_estimate {
                true => SamplerSetup::new(s.sampler, s.samples, s.seed),
                false => SamplerSetup::whole(s.sampler, s.samples, s.seed),
            }
            .isolating(s.isolate)
            .stratifying(integrator::first_hit_dimensions(&scene)),
            sample_time: scene.camera.has_motion() && scene.has_motion(),
            scene,
            bvh,
            film,
            pass_buffer,
            stats: SessionStats::default(),
            history: History::default(),
            estimate: None,
            relative_error: None,
            error_goal: None,
            goal_reached: None,
        })
    }

    /// The scene.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// The shared hierarchy.
    pub fn bvh(&self) -> &Arc<Bvh> {
        &self.bvh
    }

    /// The film so far.
    pub fn film(&self) -> &Film {
        &self.film
    }

    /// Ends the session, freeing the pass buffer and (unless shared) the hierarchy, and
    /// returns the scene and the film.
    pub fn finish(self) -> (Scene, Film) {
        (self.scene, self.film)
    }

    /// Totals so far.
    pub fn stats(&self) -> SessionStats {
        self.stats
    }

    /// The film's estimated RMSE after the newest pass (none before two), as computed when
    /// the pass finished: readers need not scan the film again.
    pub fn estimated_rmse(&self) -> Option<f64> {
        self.estimate
    }

    /// The record of every finished pass (shared: it stays current as passes finish).
    pub fn history(&self) -> &History {
        &self.history
    }

    /// Whether the target sample count, or the error goal, is reached.
    pub fn is_done(&self) -> bool {
        let met = |goal: f64| self.relative_error.is_some_and(|e| e <= goal);
        self.film.next_pass() >= self.scene.settings.samples || self.error_goal.is_some_and(met)
    }

    /// Renders until the estimated relative error (RMSE over the image's RMS luminance)
    /// is at most `goal`, or the target is reached, whichever comes first; `None` renders
    /// to the target alone.
    pub fn set_error_goal(&mut self, goal: Option<f64>) {
        self.error_goal = goal.filter(|g| *g > 0.0);
        self.note_goal();
    }

    /// The error goal, a fraction.
    pub fn error_goal(&self) -> Option<f64> {
        self.error_goal
    }

    /// The estimated RMSE over the image's RMS luminance after the newest pass.
    pub fn relative_error(&self) -> Option<f64> {
        self.relative_error
    }

    /// The elapsed render time at which the error goal was first met, if it was.
    pub fn goal_reached(&self) -> Option<Duration> {
        self.goal_reached
    }

    fn note_goal(&mut self) {
        let met = self
            .error_goal
            .zip(self.relative_error)
            .is_some_and(|(g, e)| e <= g);
        if met && self.goal_reached.is_none() {
            self.goal_reached = Some(self.stats.time);
        }
    }

    /// Changes the target sample count without touching the passes so far. The sample
    /// pattern keeps the stratification it started with; passes past one full set of it
    /// begin further sets, so a raised target keeps the image converging.
    pub fn set_target(&mut self, samples: u32) {
        self.scene.settings.samples = samples.max(1);
    }

    /// Renders the next pass on the current rayon pool and adds it to the film, or returns
    /// `None` (film untouched) if `stop` said so before the pass finished. `stop` is asked
    /// before every row.
    pub fn run_pass(&mut self, stop: &(dyn Fn() -> bool + Sync)) -> Option<PassStats> {
        let start = Instant::now();
        let pass = self.film.next_pass();
        let integrator = Integrator {
            scene: &self.scene,
            bvh: &self.bvh,
        };
        let size = (self.film.width(), self.film.height());
        let rays = render_rows(
            &integrator,
            (&self.sampler, self.sample_time),
            (size, pass),
            (
                &mut self.pass_buffer,
                self.adaptive.as_mut().map(Adaptive::plan_and_spreads),
            ),
            stop,
        );
        if stop() {
            return None;
        }
        if let Some(a) = &mut self.adaptive {
            a.settle(&mut self.pass_buffer, &self.film);
        }
        let moments = self.film.add_pass(&self.pass_buffer);
        if let Some(a) = &mut self.adaptive {
            a.plan(self.film.passes());
        }
        let time = start.elapsed();
        self.estimate = moments.and_then(|m| m.estimated_rmse());
        self.relative_error = moments
            .zip(self.estimate)
            .map(|(m, e)| e / m.rms_luminance().max(f64::MIN_POSITIVE));
        self.stats.passes += 1;
        self.stats.rays += rays;
        self.stats.time += time;
        self.note_goal();
        let stats = PassStats {
            pass,
            rays,
            time,
            elapsed: self.stats.time,
            estimated_rmse: self.estimate,
        };
        self.history.push(stats);
        Some(stats)
    }
}

impl RenderSession {
    /// One pass of the scene at `width x height` (a fraction of its size), off the film:
    /// the coarse image a previewer shows first after a restart, while the first full
    /// pass renders. `None` if `stop` said so.
    pub fn preview(
        &self,
        (width, height): (u32, u32),
        stop: &(dyn Fn() -> bool + Sync),
    ) -> Option<(Vec<Rgb>, RayCounts)> {
        let (width, height) = (width.max(1), height.max(1));
        let mut pixels = vec![Rgb::ZERO; width as usize * height as usize];
        let integrator = Integrator {
            scene: &self.scene,
            bvh: &self.bvh,
        };
        let rays = render_rows(
            &integrator,
            (&self.sampler, self.sample_time),
            ((width, height), 0),
            (&mut pixels, None),
            stop,
        );
        (!stop()).then_some((pixels, rays))
    }
}

/// A pass's adaptive plan over some pixels: their rates, and where the pass writes the
/// spread of each one's samples ([`Adaptive::plan_and_spreads`]).
type Plan<'a> = (&'a [f32], &'a mut [f32]);

/// One sample for every pixel of an image of `size`, pass `pass`, into `pixels`, over the
/// rayon pool, or as many as the adaptive `plan` says for each ([`adaptive::SKIPPED`]
/// where it skips one); `stop` is asked before every row.
fn render_rows(
    integrator: &Integrator,
    (sampler, sample_time): (&SamplerSetup, bool),
    (size, pass): ((u32, u32), u32),
    (pixels, plan): (&mut [Rgb], Option<Plan>),
    stop: &(dyn Fn() -> bool + Sync),
) -> RayCounts {
    let w = size.0 as usize;
    let (rates, spreads) = plan.unzip();
    let spreads: Vec<Option<&mut [f32]>> = match spreads {
        Some(s) => s.chunks_mut(w).map(Some).collect(),
        None => pixels.chunks(w).map(|_| None).collect(),
    };
    pixels
        .par_chunks_mut(w)
        .zip(spreads)
        .enumerate()
        .map(|(y, (row, spreads))| {
            if stop() {
                return RayCounts::default();
            }
            let plan = rates.map(|r| &r[y * w..(y + 1) * w]).zip(spreads);
            let at = (pass, y as u32, sample_time);
            render_row(integrator, sampler, size, at, (row, plan))
        })
        .reduce(RayCounts::default, |mut a, b| {
            a += b;
            a
        })
}

/// The samples of row `y` of an image of `(w, h)` in one pass: one a pixel, or as many as
/// the row's adaptive `plan` (where given) says, each pixel's mean into `row`.
fn render_row(
    integrator: &Integrator,
    sampler: &SamplerSetup,
    size: (u32, u32),
    (pass, y, sample_time): (u32, u32, bool),
    (row, plan): (&mut [Rgb], Option<Plan>),
) -> RayCounts {
    let pass = sampler.pass(pass);
    let mut tracer = Tracer {
        integrator,
        pass: &pass,
        size,
        y,
        sample_time,
        columns: ArrayVec::new(),
        samplers: ArrayVec::new(),
        counts: RayCounts::default(),
    };
    let Some((rates, spreads)) = plan else {
        for x in 0..row.len() {
            tracer.push((x, 0), row, None);
        }
        tracer.flush(row, None);
        return tracer.counts;
    };
    let mut stats = vec![Spread::default(); row.len()];
    for (x, &rate) in rates.iter().enumerate() {
        let pixel = tracer.pixel(x);
        if rate < 1.0 && pass.roulette(pixel) >= rate {
            row[x] = adaptive::SKIPPED;
            continue;
        }
        for extra in 0..adaptive::samples(rate) {
            tracer.push((x, extra), row, Some(&mut stats));
        }
    }
    tracer.flush(row, Some(&mut stats));
    for ((out, spread), (stats, &rate)) in row.iter_mut().zip(spreads).zip(stats.iter().zip(rates))
    {
        if !out.x.is_nan() {
            *out /= adaptive::samples(rate) as f32;
        }
        *spread = stats.m2();
    }
    tracer.counts
}

/// Traces the samples of one row of one pass in packets: camera rays of up to `PACKET`
/// samples, neighbouring pixels' or one pixel's, are made, traced and shaded together,
/// their first shadow rays too. They share node loads, and their arithmetic runs in lanes.
/// What each finds is what it would alone (see `Camera::ray_packet`, `bvh::packet` and
/// `Integrator::radiance_of_camera_packet`), so how samples are batched leaves the image
/// as it is.
struct Tracer<'a> {
    integrator: &'a Integrator<'a>,
    pass: &'a PassSampler<'a>,
    size: (u32, u32),
    y: u32,
    sample_time: bool,
    /// The samples waiting for a packet: each one's column, and its sampler (made as it
    /// comes: collected at the flush, the samplers cost a copy of the whole batch).
    columns: ArrayVec<usize, PACKET>,
    samplers: ArrayVec<PixelSampler<'a>, PACKET>,
    counts: RayCounts,
}

impl Tracer<'_> {
    /// The row-major index of the row's pixel at column `x`.
    fn pixel(&self, x: usize) -> u64 {
        self.y as u64 * self.size.0 as u64 + x as u64
    }

    /// Takes sample `(x, extra)` (extra 0 the pixel's own, [`PassSampler::extra`] from 1)
    /// into the batch, tracing the batch once it is full. A pixel's own sample comes before
    /// its extra ones and clears its sum in `row`.
    // Once a sample: called, its prologue and epilogue cost about 25 instructions a
    // sample, 3% of a pinhole scene's pass; `inline` alone did not inline it.
    #[inline(always)]
    fn push(&mut self, (x, extra): (usize, u32), row: &mut [Rgb], stats: Option<&mut [Spread]>) {
        let pixel = self.pixel(x);
        self.samplers.push(match extra {
            0 => {
                row[x] = Rgb::ZERO;
                self.pass.pixel(pixel)
            }
            _ => self.pass.extra(pixel, extra),
        });
        self.columns.push(x);
        if self.columns.is_full() {
            self.flush(row, stats);
        }
    }

    /// Traces the batch, adding each sample's radiance to its pixel's in `row` and, where
    /// given, its luminance to the pixel's `stats`. Out of line: it is once a packet, and
    /// `push`, inlined into the row's loops, stays small.
    #[inline(never)]
    fn flush(&mut self, row: &mut [Rgb], stats: Option<&mut [Spread]>) {
        if self.columns.is_empty() {
            return;
        }
        let radiance = self.packet();
        for (&x, &l) in self.columns.iter().zip(&radiance) {
            row[x] += l;
        }
        if let Some(stats) = stats {
            for (&x, &l) in self.columns.iter().zip(&radiance) {
                stats[x].push(luminance(l));
            }
        }
        self.columns.clear();
        self.samplers.clear();
    }

    /// The radiance of the batch's samples; a sample that came out not finite counts as
    /// invalid and as black.
    fn packet(&mut self) -> [Rgb; PACKET] {
        let (integrator, camera) = (self.integrator, &self.integrator.scene.camera);
        let packet = SamplerPacket::new(&self.samplers);
        let at = (&self.columns[..], self.y);
        let samples = camera_samples(camera, &packet, at, self.size, self.sample_time);
        let aspect = self.size.0 as f32 / self.size.1 as f32;
        let rays = camera.ray_packet(&samples, aspect);
        let far = [f32::INFINITY; PACKET];
        let attributes = &integrator.scene.attributes;
        let hits = integrator
            .bvh
            .intersect_packet(&rays, &far[..rays.count()], attributes);
        self.counts.camera += rays.count() as u64;
        let hits = &hits[..rays.count()];
        let counts = &mut self.counts;
        let mut radiance = integrator.radiance_of_camera_packet(&rays, hits, &packet, counts);
        for l in &mut radiance[..self.columns.len()] {
            if !l.is_finite() {
                counts.invalid += 1;
                *l = Rgb::ZERO;
            }
        }
        radiance
    }
}

/// The camera samples of `packet`'s lanes, lane `i` at column `columns[i]` of row `y` of an
/// image of `(w, h)`: their film positions, lens samples and times.
fn camera_samples(
    camera: &Camera,
    packet: &SamplerPacket,
    (columns, y): (&[usize], u32),
    (w, h): (u32, u32),
    sample_time: bool,
) -> CameraSamples {
    // A scene pays only for the effects it uses: no lens or time sample otherwise. Those it
    // uses are drawn together (see `SamplerPacket::get`).
    const PIXEL: (Effect, u32) = (Effect::Pixel, DIM_PIXEL);
    const LENS: (Effect, u32) = (Effect::Lens, DIM_LENS);
    const TIME: (Effect, u32) = (Effect::Time, DIM_TIME);
    let (pixel, lens, time) = match (camera.has_lens(), sample_time) {
        (false, false) => {
            let [u] = packet.get([PIXEL]);
            (u, None, None)
        }
        (true, false) => {
            let [u, l] = packet.get([PIXEL, LENS]);
            (u, Some(l), None)
        }
        (false, true) => {
            let [u, t] = packet.get([PIXEL, TIME]);
            (u, None, Some(t))
        }
        (true, true) => {
            let [u, l, t] = packet.get([PIXEL, LENS, TIME]);
            (u, Some(l), Some(t))
        }
    };
    let mut samples = CameraSamples::new(packet.len());
    for (l, &x) in columns.iter().enumerate() {
        samples.film.x[l] = (x as f32 + pixel.x[l]) / w as f32;
        samples.film.y[l] = (y as f32 + pixel.y[l]) / h as f32;
    }
    if let Some(lens) = lens {
        samples.lens = lens;
    }
    samples.time = match time {
        Some(u) => u.x.map(|u| camera.time(u)),
        None => [camera.shutter[0]; PACKET],
    };
    samples
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(pass: u32) -> PassStats {
        PassStats {
            pass,
            rays: RayCounts::default(),
            time: Duration::from_millis(1),
            elapsed: Duration::from_millis(pass as u64 + 1),
            estimated_rmse: None,
        }
    }

    #[test]
    fn the_history_keeps_every_pass_then_thins_evenly() {
        let h = History::default();
        let n = History::CAP as u32;
        for pass in 0..n {
            h.push(record(pass));
        }
        assert_eq!(h.len(), History::CAP, "every pass up to the cap");
        // One more: every other record goes, and odd passes are no longer recorded.
        for pass in n..n + 10 {
            h.push(record(pass));
        }
        let r = h.records();
        assert_eq!(r.len(), History::CAP / 2 + 5);
        assert!(r.iter().all(|s| s.pass % 2 == 0));
        assert_eq!((r[0].pass, r.last().unwrap().pass), (0, n + 8));
        assert!(r.windows(2).all(|w| w[1].pass == w[0].pass + 2));
    }
}
