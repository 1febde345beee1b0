//! The progressive driver: a worker thread of its own that runs passes on a private rayon
//! pool and hands finished passes to whoever drives it (the previewer's UI thread, a
//! headless caller), which never waits. It knows nothing of any UI.
//!
//! The driver sends [`Job`]s (a scene with its hierarchy) tagged with a generation number.
//! Starting a job bumps the shared generation, which the running pass checks before every
//! row, so a stale pass is abandoned within one row's time and leaves the film untouched.
//! Only the newest unstarted job is kept, so any burst of changes costs one restart.
//!
//! Two renders can run side by side in two [`Lane`]s (the previewer's A/B comparison):
//! the worker interleaves their passes, always running the lane with less render time so
//! far, so both get equal time, and each keeps its own film, estimate and history.

use crate::bvh::Bvh;
use crate::color::{to_srgb8, Rgb};
use crate::render::{History, RenderSession, SessionStats};
use crate::scene::Scene;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;

/// One of the two renders the worker can run side by side.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Lane {
    /// The main render (the only one outside a comparison).
    #[default]
    A,
    /// The second side of an A/B comparison.
    B,
}

impl Lane {
    /// Both lanes, in order.
    pub const ALL: [Lane; 2] = [Lane::A, Lane::B];

    fn index(self) -> usize {
        self as usize
    }

    /// "A" or "B".
    pub fn name(self) -> &'static str {
        match self {
            Lane::A => "A",
            Lane::B => "B",
        }
    }
}

/// A render to start: the scene to render and the hierarchy over its primitives.
pub struct Job {
    /// Tags every frame this job produces.
    pub generation: u64,
    /// The lane it renders in, replacing that lane's job.
    pub lane: Lane,
    /// The scene, with the previewer's settings applied.
    pub scene: Scene,
    /// Hierarchy over `scene.primitives`, shared across jobs with the same geometry, or
    /// `None` to have the worker build it (off the UI thread).
    pub bvh: Option<Arc<Bvh>>,
    /// Display exposure for the tone-mapped image.
    pub exposure: f32,
    /// Stop once the estimated relative error is at most this fraction (besides the
    /// target); `None` renders to the target.
    pub error_goal: Option<f64>,
}

/// One finished pass, resolved and tone-mapped; or, right after a restart, a coarse
/// preview of the first pass at a fraction of the resolution.
#[derive(Clone, Debug)]
pub struct Frame {
    /// The job it belongs to.
    pub generation: u64,
    /// The lane that job renders in.
    pub lane: Lane,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// The render's own size: larger than `width x height` for a preview, which is shown
    /// scaled up to it.
    pub full_size: (u32, u32),
    /// Whether this is a coarse preview (no pass of the render itself yet).
    pub preview: bool,
    /// Linear radiance, row-major, the mean of `stats.passes` passes.
    pub linear: Vec<Rgb>,
    /// The same, exposed and encoded as 8-bit sRGB (RGB triplets).
    pub srgb: Vec<u8>,
    /// Exposure used for `srgb`.
    pub exposure: f32,
    /// Totals of the session so far.
    pub stats: SessionStats,
    /// Target sample count when the frame was made.
    pub target: u32,
    /// Estimated RMSE of the image (from the even/odd pass split).
    pub estimated_rmse: Option<f64>,
    /// The same over the image's RMS luminance.
    pub relative_error: Option<f64>,
    /// The error goal, and the render time at which it was met, if it was.
    pub error_goal: Option<(f64, Option<std::time::Duration>)>,
    /// Each pixel's estimated error, row-major ([`crate::film::Film::pixel_errors`]);
    /// empty before two passes.
    pub pixel_error: Vec<f32>,
    /// The session's record of every pass so far (shared, so it keeps growing).
    pub history: History,
    /// The hierarchy the frame was rendered with, for reuse and for picking.
    pub bvh: Arc<Bvh>,
}

/// What the driver asks of one lane.
#[derive(Default)]
struct LaneControl {
    job: Option<Job>,
    target: Option<u32>,
    /// A new error goal for the running job.
    error_goal: Option<Option<f64>>,
    exposure: f32,
    retonemap: bool,
    /// Drop the lane's render.
    stop: bool,
}

impl LaneControl {
    fn asked(&self) -> bool {
        self.job.is_some()
            || self.target.is_some()
            || self.error_goal.is_some()
            || self.retonemap
            || self.stop
    }
}

/// What the driver asks of the worker, guarded by one mutex.
struct Control {
    lanes: [LaneControl; 2],
    quit: bool,
    error: Option<String>,
}

struct Shared {
    control: Mutex<Control>,
    wake: Condvar,
    /// The generation each lane should be rendering.
    generations: [AtomicU64; 2],
    paused: AtomicBool,
    busy: AtomicBool,
    latest: Mutex<[Option<Frame>; 2]>,
    notify: Box<dyn Fn() + Send + Sync>,
}

/// The handle to the worker thread; dropping it stops the thread.
pub struct Worker {
    shared: Arc<Shared>,
    thread: Option<JoinHandle<()>>,
}

impl Worker {
    /// Starts the worker with a rayon pool of `threads` threads (0 = one per core).
    /// `notify` is called after every published frame (the UI's `request_repaint`).
    pub fn spawn(threads: usize, notify: impl Fn() + Send + Sync + 'static) -> Self {
        let shared = Arc::new(Shared {
            control: Mutex::new(Control {
                lanes: Default::default(),
                quit: false,
                error: None,
            }),
            wake: Condvar::new(),
            generations: Default::default(),
            paused: AtomicBool::new(false),
            busy: AtomicBool::new(false),
            latest: Mutex::new(Default::default()),
            notify: Box::new(notify),
        });
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .thread_name(|i| format!("penumbra-render-{i}"))
            .build()
            .expect("the render thread pool starts");
        let worker_shared = Arc::clone(&shared);
        let thread = std::thread::Builder::new()
            .name("penumbra-worker".into())
            .spawn(move || pool.install(|| run(&worker_shared)))
            .expect("the worker thread starts");
        Self {
            shared,
            thread: Some(thread),
        }
    }

    /// Replaces whatever is rendering in the job's lane with `job`; a pass of that lane in
    /// flight is abandoned.
    pub fn start(&self, job: Job) {
        let i = job.lane.index();
        let mut c = lock(&self.shared.control);
        self.shared.generations[i].store(job.generation, Ordering::SeqCst);
        c.lanes[i] = LaneControl {
            exposure: job.exposure,
            job: Some(job),
            ..LaneControl::default()
        };
        self.shared.wake.notify_all();
    }

    /// Ends the render in `lane` and frees its film.
    pub fn stop(&self, lane: Lane) {
        let mut c = lock(&self.shared.control);
        self.shared.generations[lane.index()].fetch_add(1, Ordering::SeqCst);
        c.lanes[lane.index()] = LaneControl {
            stop: true,
            ..LaneControl::default()
        };
        lock(&self.shared.latest)[lane.index()] = None;
        self.shared.wake.notify_all();
    }

    fn ask(&self, lane: Lane, what: impl FnOnce(&mut LaneControl)) {
        what(&mut lock(&self.shared.control).lanes[lane.index()]);
        self.shared.wake.notify_all();
    }

    /// Changes the sample target of the job in `lane` without restarting it.
    pub fn set_target(&self, lane: Lane, samples: u32) {
        self.ask(lane, |c| c.target = Some(samples));
    }

    /// Changes the error goal of the job in `lane` without restarting it.
    pub fn set_error_goal(&self, lane: Lane, goal: Option<f64>) {
        self.ask(lane, |c| c.error_goal = Some(goal));
    }

    /// Re-encodes the image of `lane` with a new exposure; the render is not touched.
    pub fn set_exposure(&self, lane: Lane, exposure: f32) {
        self.ask(lane, |c| {
            c.exposure = exposure;
            c.retonemap = true;
        });
    }

    /// Pauses (abandoning the pass in flight) or resumes.
    pub fn set_paused(&self, paused: bool) {
        let _c = lock(&self.shared.control);
        self.shared.paused.store(paused, Ordering::SeqCst);
        self.shared.wake.notify_all();
    }

    /// Whether the worker is paused.
    pub fn is_paused(&self) -> bool {
        self.shared.paused.load(Ordering::SeqCst)
    }

    /// Whether a pass is being rendered right now.
    pub fn is_busy(&self) -> bool {
        self.shared.busy.load(Ordering::SeqCst)
    }

    /// The newest finished frame of `lane` since the last call, if any.
    pub fn take_frame(&self, lane: Lane) -> Option<Frame> {
        lock(&self.shared.latest)[lane.index()].take()
    }

    /// A job the worker could not start (for example, out of memory for the film).
    pub fn take_error(&self) -> Option<String> {
        lock(&self.shared.control).error.take()
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        lock(&self.shared.control).quit = true;
        for g in &self.shared.generations {
            g.fetch_add(1, Ordering::SeqCst);
        }
        self.shared.wake.notify_all();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// A poisoned lock only means another thread panicked mid-update of plain values; the
/// values are still usable, and the worker must not take the UI down with it.
pub(crate) fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// The coarse previews rendered after every restart, as fractions of the resolution:
/// 1/8, then 1/4, then the render itself (as Cycles' viewport does), so the first image of
/// any change comes within tens of milliseconds at any size.
const PREVIEW_DIVISORS: [u32; 2] = [8, 4];

/// A preview smaller than this many pixels is not worth a frame.
const MIN_PREVIEW_PIXELS: u64 = 1024;

/// The shortest time between two frames published for the same job: 20 a second. Each
/// frame costs the window two repaints (egui paints again after a texture changes), and
/// on Mesa's software GL a repaint of the 1180 x 720 previewer took tens of milliseconds
/// of the CPU the render wants; a job's first frame, its previews and its last are never
/// held back.
const MIN_FRAME_INTERVAL: std::time::Duration = std::time::Duration::from_millis(50);

/// The session of the newest job and the previews it still owes.
struct Running {
    generation: u64,
    lane: Lane,
    session: RenderSession,
    previews: Vec<(u32, u32)>,
    published: Option<std::time::Instant>,
}

impl Running {
    fn new(generation: u64, lane: Lane, session: RenderSession) -> Self {
        let s = session.scene().settings;
        let previews = PREVIEW_DIVISORS
            .iter()
            .map(|d| (s.width / d, s.height / d))
            .filter(|(w, h)| *w as u64 * *h as u64 >= MIN_PREVIEW_PIXELS)
            .rev()
            .collect();
        Self {
            generation,
            lane,
            session,
            previews,
            published: None,
        }
    }
}

/// The worker loop: wait for something to do, take what was asked of each lane, render
/// one step of the lane whose turn it is, publish.
fn run(shared: &Shared) {
    let mut lanes: [Option<Running>; 2] = Default::default();
    loop {
        let asks = {
            let mut c = lock(&shared.control);
            loop {
                let idle = lanes.iter().flatten().all(|r| r.session.is_done())
                    || shared.paused.load(Ordering::SeqCst);
                if c.quit || c.lanes.iter().any(LaneControl::asked) || !idle {
                    break;
                }
                c = shared.wake.wait(c).unwrap_or_else(|e| e.into_inner());
            }
            if c.quit {
                return;
            }
            c.lanes.each_mut().map(|l| LaneControl {
                job: l.job.take(),
                target: l.target.take(),
                error_goal: l.error_goal.take(),
                exposure: l.exposure,
                retonemap: std::mem::take(&mut l.retonemap),
                stop: std::mem::take(&mut l.stop),
            })
        };
        for (lane, ask) in Lane::ALL.into_iter().zip(asks) {
            take_asks(shared, lane, &mut lanes[lane.index()], ask);
        }
        if shared.paused.load(Ordering::SeqCst) {
            continue;
        }
        if let Some(r) = next_turn(&mut lanes) {
            step(shared, r);
        }
    }
}

/// Acts on what was asked of one lane: a new job, a new target or goal, a new exposure.
fn take_asks(shared: &Shared, lane: Lane, running: &mut Option<Running>, ask: LaneControl) {
    if ask.stop {
        *running = None;
    }
    if let Some(job) = ask.job {
        // Drop the old session first, so two films of one lane never coexist. A job that
        // arrives during a long build is picked up right after: the first pass of this one
        // sees the newer generation and stops at once.
        *running = None;
        let shutter = job.scene.camera.shutter;
        let bvh = job
            .bvh
            .unwrap_or_else(|| Arc::new(Bvh::build(&job.scene.primitives, shutter)));
        match RenderSession::with_bvh(job.scene, bvh) {
            Ok(mut s) => {
                s.set_error_goal(job.error_goal);
                *running = Some(Running::new(job.generation, lane, s));
            }
            Err(e) => lock(&shared.control).error = Some(e),
        }
    }
    let Some(r) = running.as_mut() else { return };
    if let Some(target) = ask.target {
        r.session.set_target(target);
    }
    if let Some(goal) = ask.error_goal {
        r.session.set_error_goal(goal);
    }
    // The status line shows the new target or goal, and whether it is met, even when no
    // pass follows (a target lowered below the passes done); a new exposure shows at once.
    let changed = ask.target.is_some() || ask.error_goal.is_some() || ask.retonemap;
    if changed && r.session.film().passes() > 0 {
        r.published = None;
        publish(shared, r, None, ask.exposure);
    }
}

/// The render whose turn it is: one still owing a preview, else the unfinished one with
/// less render time so far, so the two sides of a comparison get equal time.
fn next_turn(lanes: &mut [Option<Running>; 2]) -> Option<&mut Running> {
    let owes_preview = |r: &Running| !r.previews.is_empty() && r.session.film().passes() == 0;
    lanes
        .iter_mut()
        .flatten()
        .filter(|r| !r.session.is_done())
        .min_by_key(|r| (!owes_preview(r), r.session.stats().time))
}

/// Renders the next preview or pass of `r` and publishes it, unless it was cancelled.
fn step(shared: &Shared, r: &mut Running) {
    shared.busy.store(true, Ordering::SeqCst);
    let generation = &shared.generations[r.lane.index()];
    let stop = || {
        generation.load(Ordering::Relaxed) != r.generation || shared.paused.load(Ordering::Relaxed)
    };
    // A preview still owed comes before the first pass; a cancelled one is not owed.
    let preview = r.previews.pop().filter(|_| r.session.film().passes() == 0);
    let finished = match preview {
        Some(size) => r
            .session
            .preview(size, &stop)
            .map(|(pixels, _)| Some((size, pixels))),
        None => r.session.run_pass(&stop).map(|_| None),
    };
    shared.busy.store(false, Ordering::SeqCst);
    if let Some(preview) = finished {
        let exposure = lock(&shared.control).lanes[r.lane.index()].exposure;
        publish(shared, r, preview, exposure);
    }
}

/// Hands the newest image to the driver: the film's, or a `preview`'s. A frame for the
/// same job within [`MIN_FRAME_INTERVAL`] of the last is skipped, unless the render is
/// done.
fn publish(
    shared: &Shared,
    r: &mut Running,
    preview: Option<((u32, u32), Vec<Rgb>)>,
    exposure: f32,
) {
    let (s, generation, lane) = (&r.session, r.generation, r.lane);
    let fresh = r
        .published
        .is_some_and(|t| t.elapsed() < MIN_FRAME_INTERVAL);
    if fresh && !s.is_done() && preview.is_none() {
        return;
    }
    r.published = Some(std::time::Instant::now());
    let film = s.film();
    let full_size = (film.width(), film.height());
    let is_preview = preview.is_some();
    let ((width, height), linear) = match preview {
        Some(p) => p,
        None => (full_size, film.resolve()),
    };
    let srgb = linear.iter().flat_map(|&c| to_srgb8(c, exposure)).collect();
    let frame = Frame {
        generation,
        lane,
        width,
        height,
        full_size,
        preview: is_preview,
        linear,
        srgb,
        exposure,
        stats: s.stats(),
        target: s.scene().settings.samples,
        estimated_rmse: s.estimated_rmse(),
        relative_error: s.relative_error(),
        error_goal: s.error_goal().map(|g| (g, s.goal_reached())),
        pixel_error: if is_preview {
            Vec::new()
        } else {
            film.pixel_errors()
        },
        history: s.history().clone(),
        bvh: Arc::clone(s.bvh()),
    };
    // A frame of a lane stopped or restarted meanwhile is not handed over.
    if shared.generations[lane.index()].load(Ordering::SeqCst) == generation {
        lock(&shared.latest)[lane.index()] = Some(frame);
    }
    (shared.notify)();
}
