//! The progressive driver: a worker thread of its own that runs passes on a private rayon
//! pool and hands finished passes to whoever drives it (the previewer's UI thread, a
//! headless caller), which never waits. It knows nothing of any UI.
//!
//! The driver sends [`Job`]s (a scene with its hierarchy) tagged with a generation number.
//! Starting a job bumps the shared generation, which the running pass checks before every
//! row, so a stale pass is abandoned within one row's time and leaves the film untouched.
//! Only the newest unstarted job is kept, so any burst of changes costs one restart.

use crate::bvh::Bvh;
use crate::color::{to_srgb8, Rgb};
use crate::render::{History, RenderSession, SessionStats};
use crate::scene::Scene;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;

/// A render to start: the scene to render and the hierarchy over its primitives.
pub struct Job {
    /// Tags every frame this job produces.
    pub generation: u64,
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

/// What the driver asks of the worker, guarded by one mutex.
struct Control {
    job: Option<Job>,
    target: Option<u32>,
    /// A new error goal for the running job.
    error_goal: Option<Option<f64>>,
    exposure: f32,
    retonemap: bool,
    quit: bool,
    error: Option<String>,
}

struct Shared {
    control: Mutex<Control>,
    wake: Condvar,
    generation: AtomicU64,
    paused: AtomicBool,
    busy: AtomicBool,
    latest: Mutex<Option<Frame>>,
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
                job: None,
                target: None,
                error_goal: None,
                exposure: 1.0,
                retonemap: false,
                quit: false,
                error: None,
            }),
            wake: Condvar::new(),
            generation: AtomicU64::new(0),
            paused: AtomicBool::new(false),
            busy: AtomicBool::new(false),
            latest: Mutex::new(None),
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

    /// Replaces whatever is rendering with `job`; the running pass is abandoned.
    pub fn start(&self, job: Job) {
        let mut c = lock(&self.shared.control);
        self.shared
            .generation
            .store(job.generation, Ordering::SeqCst);
        c.exposure = job.exposure;
        c.target = None;
        c.error_goal = None;
        c.job = Some(job);
        self.shared.wake.notify_all();
    }

    /// Changes the sample target of the running job without restarting it.
    pub fn set_target(&self, samples: u32) {
        lock(&self.shared.control).target = Some(samples);
        self.shared.wake.notify_all();
    }

    /// Changes the error goal of the running job without restarting it.
    pub fn set_error_goal(&self, goal: Option<f64>) {
        lock(&self.shared.control).error_goal = Some(goal);
        self.shared.wake.notify_all();
    }

    /// Re-encodes the current image with a new exposure; the render is not touched.
    pub fn set_exposure(&self, exposure: f32) {
        let mut c = lock(&self.shared.control);
        c.exposure = exposure;
        c.retonemap = true;
        self.shared.wake.notify_all();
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

    /// The newest finished frame since the last call, if any.
    pub fn take_frame(&self) -> Option<Frame> {
        lock(&self.shared.latest).take()
    }

    /// A job the worker could not start (for example, out of memory for the film).
    pub fn take_error(&self) -> Option<String> {
        lock(&self.shared.control).error.take()
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        lock(&self.shared.control).quit = true;
        self.shared.generation.fetch_add(1, Ordering::SeqCst);
        self.shared.wake.notify_all();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// A poisoned lock only means another thread panicked mid-update of plain values; the
/// values are still usable, and the worker must not take the UI down with it.
fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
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
    session: RenderSession,
    previews: Vec<(u32, u32)>,
    published: Option<std::time::Instant>,
}

impl Running {
    fn new(generation: u64, session: RenderSession) -> Self {
        let s = session.scene().settings;
        let previews = PREVIEW_DIVISORS
            .iter()
            .map(|d| (s.width / d, s.height / d))
            .filter(|(w, h)| *w as u64 * *h as u64 >= MIN_PREVIEW_PIXELS)
            .rev()
            .collect();
        Self {
            generation,
            session,
            previews,
            published: None,
        }
    }
}

/// The worker loop: wait for something to do, do one step of it, publish.
fn run(shared: &Shared) {
    let mut session: Option<Running> = None;
    loop {
        let (job, (target, goal), retonemap, exposure) = {
            let mut c = lock(&shared.control);
            loop {
                let idle = session.as_ref().is_none_or(|r| r.session.is_done())
                    || shared.paused.load(Ordering::SeqCst);
                let asked = c.job.is_some() || c.target.is_some() || c.error_goal.is_some();
                if c.quit || asked || c.retonemap || !idle {
                    break;
                }
                c = shared.wake.wait(c).unwrap_or_else(|e| e.into_inner());
            }
            if c.quit {
                return;
            }
            (
                c.job.take(),
                (c.target.take(), c.error_goal.take()),
                std::mem::take(&mut c.retonemap),
                c.exposure,
            )
        };
        if let Some(job) = job {
            // Drop the old session first, so two films never coexist. A job that arrives
            // during a long build is picked up right after: the first pass of this one sees
            // the newer generation and stops at once.
            session = None;
            let shutter = job.scene.camera.shutter;
            let bvh = job
                .bvh
                .unwrap_or_else(|| Arc::new(Bvh::build(&job.scene.primitives, shutter)));
            match RenderSession::with_bvh(job.scene, bvh) {
                Ok(mut s) => {
                    s.set_error_goal(job.error_goal);
                    session = Some(Running::new(job.generation, s));
                }
                Err(e) => lock(&shared.control).error = Some(e),
            }
        }
        let Some(r) = session.as_mut() else {
            continue;
        };
        if let Some(target) = target {
            r.session.set_target(target);
        }
        if let Some(goal) = goal {
            r.session.set_error_goal(goal);
        }
        // The status line shows the new target or goal, and whether it is met, even when
        // no pass follows (a target lowered below the passes done).
        if (target.is_some() || goal.is_some()) && r.session.film().passes() > 0 {
            r.published = None;
            publish(shared, r, None, exposure);
        }
        let generation = r.generation;
        if retonemap && r.session.film().passes() > 0 {
            r.published = None;
            publish(shared, r, None, exposure);
        }
        if r.session.is_done() || shared.paused.load(Ordering::SeqCst) {
            continue;
        }
        shared.busy.store(true, Ordering::SeqCst);
        let stop = || {
            shared.generation.load(Ordering::Relaxed) != generation
                || shared.paused.load(Ordering::Relaxed)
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
            let exposure = lock(&shared.control).exposure;
            publish(shared, r, preview, exposure);
        }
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
    let (s, generation) = (&r.session, r.generation);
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
    *lock(&shared.latest) = Some(frame);
    (shared.notify)();
}
