//! The previewer's state and its behaviour: which scene is open, what the controls say,
//! what the worker is rendering, and the newest image; opening, reloading on change,
//! restarting only when the image's meaning changes, and saving snapshots; and the A/B
//! comparison, two renders of the scene side by side with settings of their own.
//!
//! A comparison keeps two [`Side`]s; the one the controls edit is always `side` (with
//! `settings`), the other waits in `other`, and switching sides swaps the two, so every
//! behaviour of one render serves either side unchanged.

use super::dialogs::{self, Answer, PathDialog, Purpose};
use super::panels::{self, Actions};
use super::view::ImageView;
use crate::bvh::Bvh;
use crate::driver::{lock, Frame, Job, Lane, Worker};
use crate::math::Point2;
use crate::output::{render_metadata, write_image, Image};
use crate::scene::{self, Scene, SceneError};
use crate::settings::Settings;
use egui::{TextureHandle, TextureOptions, Vec2};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU8, Ordering};
use std::sync::{mpsc, Arc, Mutex, OnceLock};
use std::time::{Duration, Instant, SystemTime};

/// How often the watched scene file is checked for changes.
const RELOAD_POLL: Duration = Duration::from_millis(200);

/// Save the image after a number of passes, then close: for scripts and CI.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SnapshotPlan {
    /// Passes to render before saving.
    pub after: u32,
    /// Where to save the PNG.
    pub path: PathBuf,
}

/// What identifies a version of the scene file on disk.
type FileStamp = (SystemTime, u64);

/// A scene being read by a loader thread.
struct Loading {
    path: PathBuf,
    result: mpsc::Receiver<Result<Scene, SceneError>>,
}

/// The scene file last opened, and the version of it last seen.
struct Watch {
    path: PathBuf,
    stamp: Option<FileStamp>,
}

/// Watches the scene file last opened (whether or not it loaded: a scene that fails is
/// fixed by editing it) from a thread of its own, every [`RELOAD_POLL`], and wakes the UI
/// when it changes. A timer in the UI would depend on repaints: egui drops a delayed
/// repaint request whenever any other frame runs first, so an idle window stopped looking.
struct Watcher {
    watch: Arc<Mutex<Option<Watch>>>,
    changed: Arc<AtomicBool>,
}

impl Watcher {
    fn spawn(repaint: Arc<OnceLock<egui::Context>>) -> Self {
        let watch: Arc<Mutex<Option<Watch>>> = Arc::default();
        let changed = Arc::new(AtomicBool::new(false));
        let (weak, flag) = (Arc::downgrade(&watch), Arc::clone(&changed));
        std::thread::spawn(move || {
            // Ends with the previewer, when the watch it shares is dropped.
            while let Some(watch) = weak.upgrade() {
                if let Some(w) = lock(&watch).as_mut() {
                    let now = file_stamp(&w.path);
                    if now != w.stamp {
                        w.stamp = now;
                        flag.store(true, Ordering::SeqCst);
                        if let Some(ctx) = repaint.get() {
                            ctx.request_repaint();
                        }
                    }
                }
                drop(watch);
                std::thread::sleep(RELOAD_POLL);
            }
        });
        Self { watch, changed }
    }

    /// Watches `path` from its present version on.
    fn set(&self, path: &Path) {
        *lock(&self.watch) = Some(Watch {
            path: path.to_path_buf(),
            stamp: file_stamp(path),
        });
    }

    /// The watched file, if it changed since the last call.
    fn take_change(&self) -> Option<PathBuf> {
        if !self.changed.swap(false, Ordering::SeqCst) {
            return None;
        }
        lock(&self.watch).as_ref().map(|w| w.path.clone())
    }
}

/// One render on display: the settings it runs with, its lane in the worker, the newest
/// frame and texture, and its chart.
struct Side {
    lane: Lane,
    running: Option<Settings>,
    /// The generation of the job this side last started.
    generation: u64,
    frame: Option<Frame>,
    texture: Option<TextureHandle>,
    restart_at: Option<Instant>,
    first_image: Option<Duration>,
    /// Error against time, for this render and the last few before it.
    chart: super::chart::ErrorChart,
}

impl Side {
    fn new(lane: Lane) -> Self {
        Self {
            lane,
            running: None,
            generation: 0,
            frame: None,
            texture: None,
            restart_at: None,
            first_image: None,
            chart: Default::default(),
        }
    }
}

/// The side of a comparison the controls do not edit now, with its settings.
struct Other {
    settings: Settings,
    side: Side,
}

/// The previewer.
pub struct Previewer {
    scene_path: Option<PathBuf>,
    base: Option<Scene>,
    bvh: Option<Arc<Bvh>>,
    /// The shutter interval of the last job: the one `bvh` bounds moving primitives over.
    bvh_shutter: [f32; 2],
    /// The controls' values (in a comparison, those of the side they edit).
    pub settings: Settings,
    /// The render the controls drive.
    side: Side,
    /// The other side of an A/B comparison, while one is on.
    other: Option<Other>,
    /// Where the A/B divider stands, as a fraction of the image's width from the left.
    divider: f32,
    /// Whether the view shows the difference of the two sides.
    difference: bool,
    difference_texture: Option<TextureHandle>,
    /// The difference view's status line, made with its texture.
    difference_status: Option<String>,
    /// Whether a side has a new frame the difference view has not taken in.
    difference_stale: bool,
    /// The generation of the newest job started, on either side.
    generation: u64,
    worker: Worker,
    repaint: Arc<OnceLock<egui::Context>>,
    error: Option<String>,
    notice: Option<String>,
    watcher: Watcher,
    view: ImageView,
    /// Smoothed CPU time per UI frame, ms: eframe's measure of its whole frame (layout and
    /// tessellation included) when in a window, else this code's own part.
    ui_ms: f32,
    /// Frames drawn, and when the first was.
    frames: (u64, Option<Instant>),
    /// eframe's CPU time of the previous frame, handed in before each frame.
    frame_cpu_ms: Option<f32>,
    snapshot: Option<SnapshotPlan>,
    exit: Arc<AtomicU8>,
    loading: Option<Loading>,
    /// A snapshot whose settings apply once its scene has loaded.
    restoring: Option<Restore>,
    /// The window's own file dialog, while one is open.
    dialog: Option<PathDialog>,
    /// Why the system's file dialog cannot be shown, once that is known.
    no_system_dialog: Option<String>,
    /// What the pixel under the pointer holds, as the status line shows it.
    inspected: Option<String>,
    /// Whether the shortcuts window is open.
    help: bool,
    /// Whether the view shows the error heat map.
    error_map: bool,
    /// The control values from before an Escape left a number field, to put back.
    escaped: Option<Settings>,
    /// Whether a text field had the keyboard at the end of the last frame.
    typing: bool,
    /// Scene files opened, newest first, and the file that keeps them, if any.
    recent: Vec<PathBuf>,
    recent_file: Option<PathBuf>,
}

/// How many recent files the Open menu lists.
const RECENT: usize = 8;

/// A snapshot being restored: its scene is loading.
struct Restore {
    png: PathBuf,
    scene: PathBuf,
    snapshot: crate::output::Snapshot,
}

impl Previewer {
    /// A previewer with no scene open, rendering on `threads` threads (0 = all cores).
    /// With a `snapshot` plan it saves and closes by itself, leaving its exit status in
    /// `exit` (0 saved, 1 could not save, 2 bad scene).
    pub fn new(threads: usize, snapshot: Option<SnapshotPlan>, exit: Arc<AtomicU8>) -> Self {
        let repaint: Arc<OnceLock<egui::Context>> = Arc::new(OnceLock::new());
        let notify = Arc::clone(&repaint);
        // The driver hands over at most one image per display frame (see its
        // `MIN_FRAME_INTERVAL`), so each one may repaint at once.
        let worker = Worker::spawn(threads, move || {
            if let Some(ctx) = notify.get() {
                ctx.request_repaint();
            }
        });
        let watcher = Watcher::spawn(Arc::clone(&repaint));
        Self {
            scene_path: None,
            base: None,
            bvh: None,
            bvh_shutter: [0.0; 2],
            settings: Settings::from_scene(&empty_scene()),
            side: Side::new(Lane::A),
            other: None,
            divider: 0.5,
            difference: false,
            difference_texture: None,
            difference_status: None,
            difference_stale: false,
            generation: 0,
            worker,
            repaint,
            error: None,
            notice: None,
            watcher,
            view: ImageView::default(),
            ui_ms: 0.0,
            frames: (0, None),
            frame_cpu_ms: None,
            snapshot,
            exit,
            loading: None,
            restoring: None,
            dialog: None,
            no_system_dialog: None,
            inspected: None,
            help: false,
            error_map: false,
            escaped: None,
            typing: false,
            recent: Vec::new(),
            recent_file: None,
        }
    }

    /// Keeps the recent files in `file` (one path a line), reading those it holds.
    pub fn remember_recent_in(&mut self, file: &Path) {
        self.recent = crate::files::read_bounded(file, 1 << 16, "recent-files list")
            .map(|bytes| {
                String::from_utf8_lossy(&bytes)
                    .lines()
                    .filter(|l| !l.is_empty())
                    .map(PathBuf::from)
                    .take(RECENT)
                    .collect()
            })
            .unwrap_or_default();
        self.recent_file = Some(file.to_path_buf());
    }

    /// The recent files, newest first.
    pub fn recent(&self) -> &[PathBuf] {
        &self.recent
    }

    fn add_recent(&mut self, path: &Path) {
        let path = std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf());
        self.recent.retain(|p| *p != path);
        self.recent.insert(0, path);
        self.recent.truncate(RECENT);
        let Some(file) = &self.recent_file else {
            return;
        };
        let text: String = self
            .recent
            .iter()
            .map(|p| format!("{}\n", p.display()))
            .collect();
        // Remembering is a convenience: a list that cannot be written costs nothing else.
        let _ = file.parent().map(std::fs::create_dir_all);
        let _ = crate::files::write_output(file, |w| std::io::Write::write_all(w, text.as_bytes()));
    }

    /// Uses the window's own file dialog, never the system's (tests; a desktop whose
    /// portal misbehaves).
    pub fn use_own_dialogs(&mut self, why: &str) {
        self.no_system_dialog = Some(why.to_string());
    }

    /// The window's own file dialog, while one is open.
    pub fn dialog(&self) -> Option<&PathDialog> {
        self.dialog.as_ref()
    }

    /// Asks where to open from or save to: the system's dialog, or where it cannot be
    /// shown, the window's own (saying why).
    pub fn ask_path(&mut self, purpose: Purpose) {
        let folder = self
            .scene_path
            .as_deref()
            .and_then(Path::parent)
            .map_or_else(|| PathBuf::from("."), Path::to_path_buf);
        let folder = if folder.as_os_str().is_empty() {
            PathBuf::from(".")
        } else {
            folder
        };
        let name = match purpose {
            Purpose::Open => String::new(),
            Purpose::SaveAs => self.default_snapshot_name(),
        };
        if self.no_system_dialog.is_none() {
            match dialogs::system(purpose, &folder, &name) {
                Ok(Some(path)) => return self.chosen(purpose, &path),
                Ok(None) => return,
                Err(why) => self.no_system_dialog = Some(why),
            }
        }
        let why = self.no_system_dialog.as_deref().unwrap_or_default();
        self.dialog = Some(PathDialog::new(purpose, &folder, &name, why));
    }

    fn chosen(&mut self, purpose: Purpose, path: &Path) {
        match purpose {
            Purpose::Open => self.open_any(path),
            Purpose::SaveAs => {
                self.notice = Some(match self.save_snapshot(path) {
                    Ok(()) => format!("saved {}", path.display()),
                    Err(e) => e,
                });
            }
        }
    }

    fn dialog_ui(&mut self, ctx: &egui::Context) {
        let Some(dialog) = &mut self.dialog else {
            return;
        };
        let purpose = dialog.purpose();
        match dialog.show(ctx) {
            Answer::Open => {}
            Answer::Cancelled => self.dialog = None,
            Answer::Chosen(path) => {
                self.dialog = None;
                self.chosen(purpose, &path);
            }
        }
    }

    /// Connects the worker's "frame ready" signal to `ctx`'s repaint.
    pub fn attach(&self, ctx: &egui::Context) {
        let _ = self.repaint.set(ctx.clone());
    }

    /// The generation of the render the worker is asked for; bumps on every restart.
    pub fn generation(&self) -> u64 {
        self.generation
    }

    /// The newest image shown (in a comparison, the edited side's), if any.
    pub fn frame(&self) -> Option<&Frame> {
        self.side.frame.as_ref()
    }

    /// The scene error on display, if the last load failed.
    pub fn error(&self) -> Option<&str> {
        self.error.as_deref()
    }

    /// Starts reading the scene at `path` on a thread of its own (meshes and textures can
    /// take a while; the UI never waits for them); [`Previewer::poll`] takes the result.
    /// A newer `open` supersedes one still loading.
    pub fn open(&mut self, path: &Path) {
        let (tx, rx) = mpsc::channel();
        let (file, repaint) = (path.to_path_buf(), Arc::clone(&self.repaint));
        std::thread::spawn(move || {
            // The receiver is gone only if a newer load superseded this one.
            let _ = tx.send(scene::load(&file));
            if let Some(ctx) = repaint.get() {
                ctx.request_repaint();
            }
        });
        self.loading = Some(Loading {
            path: path.to_path_buf(),
            result: rx,
        });
        self.watcher.set(path);
    }

    /// Opens a scene file, or a snapshot PNG penumbra saved: then its scene, with the
    /// settings it was made with (dropped files and the Open dialog come here).
    pub fn open_any(&mut self, path: &Path) {
        let png = path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("png"));
        if !png {
            self.restoring = None;
            return self.open(path);
        }
        match snapshot_scene(path) {
            Ok((scene, snapshot)) => {
                self.open(&scene);
                self.restoring = Some(Restore {
                    png: path.to_path_buf(),
                    scene,
                    snapshot,
                });
            }
            Err(e) => self.error = Some(format!("{}: {e}", path.display())),
        }
    }

    /// Whether a scene is still being read.
    pub fn is_loading(&self) -> bool {
        self.loading.is_some()
    }

    /// Takes the result of the load in flight, if it is done.
    fn finish_loading(&mut self) {
        let Some(loading) = &self.loading else { return };
        let result = match loading.result.try_recv() {
            Ok(result) => result,
            Err(mpsc::TryRecvError::Empty) => return,
            Err(mpsc::TryRecvError::Disconnected) => Err(SceneError {
                path: loading.path.clone(),
                location: None,
                message: "the scene loader stopped unexpectedly".into(),
            }),
        };
        let Loading { path, .. } = self.loading.take().expect("checked above");
        self.loaded(&path, result);
    }

    /// Takes a loaded scene. One that failed leaves the previous scene and image in place
    /// and shows the error. Reopening the same file keeps the user's control values
    /// wherever the file did not change them.
    fn loaded(&mut self, path: &Path, result: Result<Scene, SceneError>) {
        match result {
            Ok(scene) => {
                let same_file = self.scene_path.as_deref() == Some(path);
                self.settings = match (&self.base, same_file) {
                    (Some(old), true) => self.settings.rebase(old, &scene),
                    _ => Settings::from_scene(&scene),
                };
                match (&self.base, &mut self.other, same_file) {
                    (Some(old), Some(o), true) => o.settings = o.settings.rebase(old, &scene),
                    _ => self.end_compare(),
                }
                let mut notices: Vec<String> = scene.warnings.clone();
                if let Some(r) = self.restoring.take().filter(|r| r.scene == path) {
                    notices.insert(0, self.restore(&r, &scene));
                }
                let same_geometry = self
                    .base
                    .as_ref()
                    .is_some_and(|old| old.primitives == scene.primitives);
                if !(same_file && same_geometry) {
                    self.bvh = None;
                }
                if !same_file {
                    self.view = ImageView::default();
                }
                self.notice = (!notices.is_empty()).then(|| notices.join("; "));
                self.base = Some(scene);
                self.error = None;
                self.scene_path = Some(path.to_path_buf());
                if !same_file {
                    self.add_recent(path);
                }
                if let Some(ctx) = self.repaint.get() {
                    let title = format!("{} · penumbra", path.display());
                    ctx.send_viewport_cmd(egui::ViewportCommand::Title(title));
                }
                self.restart();
                self.with_other(Self::restart);
            }
            Err(e) => {
                self.error = Some(e.to_string());
                self.restoring = None;
                if self.snapshot.is_some() {
                    eprintln!("error: {e}");
                    self.finish(2);
                }
            }
        }
    }

    /// Takes a restored snapshot's settings for `scene` (fitted to it where the scene has
    /// changed since) and says what was restored, and how the scene differs.
    fn restore(&mut self, r: &Restore, scene: &Scene) -> String {
        let s = &r.snapshot.settings;
        self.settings = s.checked(scene).unwrap_or_else(|_| s.clamped(scene));
        let now = scene::source::listing(&scene.sources);
        let differences =
            scene::source::differences(r.snapshot.sources.as_deref().unwrap_or(""), &now);
        let name = r.png.file_name().unwrap_or_default().to_string_lossy();
        if differences.is_empty() {
            format!("restored the settings of {name}")
        } else {
            format!(
                "restored the settings of {name}, but {}: the image will differ",
                differences.join("; ")
            )
        }
    }

    /// Starts the render again from pass 0 with the current settings.
    pub fn restart(&mut self) {
        let Some(base) = &self.base else { return };
        self.settings = self.settings.clamped(base);
        let scene = self.settings.apply(base);
        // Moving primitives are bounded over the shutter: a new interval needs a new tree.
        // A new tree is built by the worker, not here; it comes back with the first frame.
        let stale = scene.has_motion() && self.bvh_shutter != scene.camera.shutter;
        if stale {
            self.bvh = None;
        }
        self.bvh_shutter = scene.camera.shutter;
        let bvh = self.bvh.clone();
        self.generation += 1;
        self.worker.start(Job {
            generation: self.generation,
            lane: self.side.lane,
            scene,
            bvh,
            exposure: self.settings.exposure(),
            error_goal: self.settings.error_goal(),
        });
        self.side.generation = self.generation;
        self.side.running = Some(self.settings.clone());
        self.side.restart_at = Some(Instant::now());
        self.side.first_image = None;
    }

    /// Tells the worker what changed in the settings since the render started: a restart
    /// if the image's meaning changed, otherwise just a new target or exposure.
    pub fn settings_changed(&mut self) {
        let Some(base) = &self.base else { return };
        self.settings = self.settings.clamped(base);
        let Some(running) = self.side.running.clone() else {
            return;
        };
        if running.restart_needed(&self.settings) {
            self.restart();
            return;
        }
        let lane = self.side.lane;
        if running.samples != self.settings.samples {
            self.worker.set_target(lane, self.settings.samples);
        }
        if running.error_goal_percent != self.settings.error_goal_percent {
            self.worker.set_error_goal(lane, self.settings.error_goal());
        }
        if running.exposure_stops != self.settings.exposure_stops {
            self.worker.set_exposure(lane, self.settings.exposure());
        }
        self.side.running = Some(self.settings.clone());
    }

    /// Whether the render is paused.
    pub fn is_paused(&self) -> bool {
        self.worker.is_paused()
    }

    /// Pauses or resumes the worker.
    pub fn toggle_pause(&mut self) {
        self.worker.set_paused(!self.worker.is_paused());
    }

    /// Writes the image on display to `path` as PNG (or EXR/PFM by extension, unexposed),
    /// with everything needed to reproduce it in text chunks.
    pub fn save_snapshot(&self, path: &Path) -> Result<(), String> {
        let (Some(frame), Some(base)) = (&self.side.frame, &self.base) else {
            return Err("nothing rendered yet".into());
        };
        if frame.preview {
            return Err("the first pass is still rendering: save again in a moment".into());
        }
        let image = Image {
            width: frame.width,
            height: frame.height,
            pixels: &frame.linear,
            exposure: frame.exposure,
        };
        let scene = self.settings.apply(base);
        let scene_file = self.scene_path.as_deref().unwrap_or(Path::new(""));
        let meta = render_metadata(
            &scene,
            scene_file,
            &frame.stats,
            self.side.running.as_ref().unwrap_or(&self.settings),
        );
        write_image(path, image, &meta)
    }

    /// Where a snapshot saved without asking goes: `snapshots/NAME-NNNN.png` in the scene
    /// file's folder (the current folder without a scene file), NNNN the first number not
    /// taken, so no snapshot is ever written over.
    pub fn quick_save_path(&self) -> PathBuf {
        let folder = self
            .scene_path
            .as_deref()
            .and_then(Path::parent)
            .unwrap_or(Path::new(""));
        let dir = folder.join("snapshots");
        let name = self.base.as_ref().map_or("penumbra", |s| s.name.as_str());
        (1u64..)
            .map(|n| dir.join(format!("{name}-{n:04}.png")))
            .find(|p| !p.exists())
            .expect("some number is free")
    }

    /// Saves the image on display to [`Self::quick_save_path`] (making the folder) and
    /// says where, or why not, in the notice.
    pub fn quick_save(&mut self) {
        if self.side.frame.is_none() {
            self.notice = Some("nothing rendered yet".into());
            return;
        }
        let path = self.quick_save_path();
        let folder = path.parent().unwrap_or(Path::new(""));
        let saved = std::fs::create_dir_all(folder)
            .map_err(|e| format!("{}: cannot make the folder: {e}", folder.display()))
            .and_then(|()| self.save_snapshot(&path));
        let side = self.lane_prefix(self.side.lane);
        self.notice = Some(match saved {
            Ok(()) => format!("saved {side}{}", path.display()),
            Err(e) => e,
        });
    }

    /// The notice under the status line (a save's path, a scene's warnings), if any.
    pub fn notice(&self) -> Option<&str> {
        self.notice.as_deref()
    }

    /// The default snapshot name: scene name and sample count.
    pub fn default_snapshot_name(&self) -> String {
        let name = self.base.as_ref().map_or("penumbra", |s| s.name.as_str());
        let passes = self.side.frame.as_ref().map_or(0, |f| f.stats.passes);
        format!("{name}-{passes}spp.png")
    }

    /// Takes a finished load and the worker's newest frame, reloads a changed scene file, and
    /// runs the snapshot plan. Called once per UI frame.
    pub fn poll(&mut self, ctx: &egui::Context) {
        self.finish_loading();
        if let Some(e) = self.worker.take_error() {
            self.error = Some(e);
        }
        self.take_frame(ctx);
        self.with_other(|p| p.take_frame(ctx));
        if self.difference && self.difference_stale {
            self.upload_difference(ctx);
        }
        if let Some(path) = self.watcher.take_change() {
            self.open(&path);
        }
        self.run_snapshot_plan(ctx);
    }

    /// Shows the newest frame of the edited side's job, if the worker has one.
    fn take_frame(&mut self, ctx: &egui::Context) {
        let side = &self.side;
        if let Some(frame) = self
            .worker
            .take_frame(side.lane)
            .filter(|f| f.generation == side.generation)
        {
            self.show_frame(ctx, frame);
        }
    }

    fn show_frame(&mut self, ctx: &egui::Context, frame: Frame) {
        self.difference_stale = true;
        if self.bvh.is_none() {
            self.bvh = Some(Arc::clone(&frame.bvh));
        }
        if self.side.first_image.is_none() {
            self.side.first_image = self.side.restart_at.map(|t| t.elapsed());
            if timing() {
                eprintln!(
                    "penumbra: generation {}: first image after {:.1} ms at {}x{}; UI {:.2} ms/frame",
                    frame.generation,
                    self.side.first_image.unwrap_or_default().as_secs_f64() * 1000.0,
                    frame.width,
                    frame.height,
                    self.ui_ms
                );
            }
        }
        self.upload(ctx, &frame);
        let settings = self.side.running.as_ref().unwrap_or(&self.settings);
        self.side.chart.update(&frame, settings);
        self.side.frame = Some(frame);
    }

    /// Puts `frame` on the texture: the image, or its error heat map.
    fn upload(&mut self, ctx: &egui::Context, frame: &Frame) {
        let size = [frame.width as usize, frame.height as usize];
        let image = match (self.error_map, frame.pixel_error.is_empty()) {
            (true, false) => {
                let scale = 1.0 / (3.0 * frame.estimated_rmse.unwrap_or(1.0) as f32).max(1e-12);
                let rgb: Vec<u8> = frame
                    .pixel_error
                    .iter()
                    .flat_map(|e| heat(e * scale))
                    .collect();
                egui::ColorImage::from_rgb(size, &rgb)
            }
            _ => egui::ColorImage::from_rgb(size, &frame.srgb),
        };
        set_texture(ctx, &mut self.side.texture, image);
    }

    /// Whether the view shows the per-pixel error heat map instead of the image.
    pub fn shows_error_map(&self) -> bool {
        self.error_map
    }

    /// Shows the error heat map instead of the image, or back.
    pub fn toggle_error_map(&mut self) {
        self.error_map = !self.error_map;
        self.reupload();
        self.with_other(Self::reupload);
    }

    /// Puts the frame on display on the texture again, as the view mode now asks.
    fn reupload(&mut self) {
        if let (Some(frame), Some(ctx)) = (self.side.frame.take(), self.repaint.get().cloned()) {
            self.upload(&ctx, &frame);
            self.side.frame = Some(frame);
        }
    }

    /// The live chart's curves (in a comparison, the edited side's).
    pub fn chart(&self) -> &super::chart::ErrorChart {
        &self.side.chart
    }

    /// Runs `f` on the other side of the comparison as if it were the edited one; nothing
    /// without a comparison.
    fn with_other(&mut self, f: impl FnOnce(&mut Self)) {
        if self.other.is_some() {
            self.swap_sides();
            f(self);
            self.swap_sides();
        }
    }

    fn swap_sides(&mut self) {
        if let Some(o) = &mut self.other {
            std::mem::swap(&mut self.settings, &mut o.settings);
            std::mem::swap(&mut self.side, &mut o.side);
        }
    }

    /// Whether an A/B comparison is on.
    pub fn comparing(&self) -> bool {
        self.other.is_some()
    }

    /// The side the controls edit: always A outside a comparison.
    pub fn edited_side(&self) -> Lane {
        self.side.lane
    }

    /// The newest frame of `lane`'s side, if it has one.
    pub fn side_frame(&self, lane: Lane) -> Option<&Frame> {
        self.side_of(lane).and_then(|s| s.frame.as_ref())
    }

    /// The settings of `lane`'s side, if it is on.
    pub fn side_settings(&self, lane: Lane) -> Option<&Settings> {
        match &self.other {
            _ if self.side.lane == lane => Some(&self.settings),
            Some(o) if o.side.lane == lane => Some(&o.settings),
            _ => None,
        }
    }

    fn side_of(&self, lane: Lane) -> Option<&Side> {
        match &self.other {
            _ if self.side.lane == lane => Some(&self.side),
            Some(o) if o.side.lane == lane => Some(&o.side),
            _ => None,
        }
    }

    /// Starts an A/B comparison (B a copy of A, the controls then editing B, both sides
    /// rendering again from pass 0 at equal time), or ends one, keeping A.
    pub fn toggle_compare(&mut self) {
        if self.other.is_some() {
            return self.end_compare();
        }
        if self.base.is_none() {
            return;
        }
        self.other = Some(Other {
            settings: self.settings.clone(),
            side: Side::new(Lane::B),
        });
        self.restart();
        self.swap_sides();
        self.restart();
        self.notice =
            Some("comparing: the controls now edit B (X switches to A); drag the divider".into());
    }

    fn end_compare(&mut self) {
        if self.side.lane == Lane::B {
            self.swap_sides();
        }
        if self.other.take().is_some() {
            self.worker.stop(Lane::B);
            self.difference = false;
            self.reupload();
        }
    }

    /// In a comparison, makes the controls edit the other side.
    pub fn switch_side(&mut self) {
        if self.other.is_some() {
            self.swap_sides();
            self.notice = Some(format!("the controls edit {}", self.side.lane.name()));
        }
    }

    /// Where the A/B divider stands, as a fraction of the image's width.
    pub fn divider(&self) -> f32 {
        self.divider
    }

    /// Whether the view shows the difference of the two sides.
    pub fn shows_difference(&self) -> bool {
        self.difference
    }

    /// Shows the difference of the two sides of a comparison instead of them, or back.
    pub fn toggle_difference(&mut self) {
        self.difference = self.other.is_some() && !self.difference;
        self.difference_stale = true;
    }

    /// Puts the difference of the two sides' newest frames on its texture: per pixel, the
    /// length of the RGB difference over three times the two sides' estimated RMSE
    /// together, so noise alone stays dark and a real difference glows.
    fn upload_difference(&mut self, ctx: &egui::Context) {
        self.difference_stale = false;
        let Some((a, b)) = self.side_pair() else {
            self.difference_status = Some("difference: waiting for both sides".into());
            return;
        };
        let (Some(scale), Some(noise)) = (
            difference_scale(a, b),
            a.estimated_rmse.zip(b.estimated_rmse),
        ) else {
            self.difference_status = Some(
                "difference: needs both sides at the same size with two passes or more".into(),
            );
            return;
        };
        let size = [a.width as usize, a.height as usize];
        let (rgb, squares) = a.linear.iter().zip(&b.linear).fold(
            (Vec::with_capacity(3 * a.linear.len()), 0.0f64),
            |(mut rgb, sum), (p, q)| {
                let d = *p - *q;
                rgb.extend(heat(d.length() * scale));
                (rgb, sum + d.length_squared() as f64)
            },
        );
        let rms = (squares / a.linear.len().max(1) as f64).sqrt();
        let noise = noise.0.hypot(noise.1);
        self.difference_status = Some(format!(
            "difference A − B: RMS {rms:.4} (noise alone ≈ {noise:.4}); bright where it is beyond 3× the noise"
        ));
        let image = egui::ColorImage::from_rgb(size, &rgb);
        set_texture(ctx, &mut self.difference_texture, image);
    }

    /// The newest frames of A and B, in that order, while both have one.
    fn side_pair(&self) -> Option<(&Frame, &Frame)> {
        Some((self.side_frame(Lane::A)?, self.side_frame(Lane::B)?))
    }

    fn run_snapshot_plan(&mut self, ctx: &egui::Context) {
        let Some(plan) = &self.snapshot else { return };
        let done = self
            .side
            .frame
            .as_ref()
            .is_some_and(|f| f.stats.passes >= plan.after.min(f.target));
        if !done {
            return;
        }
        let code = match self.save_snapshot(&plan.path) {
            Ok(()) => 0,
            Err(e) => {
                eprintln!("error: {e}");
                1
            }
        };
        self.finish(code);
        ctx.send_viewport_cmd(egui::ViewportCommand::Close);
    }

    fn finish(&mut self, code: u8) {
        if let (true, (n, Some(first))) = (timing(), self.frames) {
            let secs = first.elapsed().as_secs_f64();
            eprintln!(
                "penumbra: UI: {n} frames in {secs:.1} s ({:.1} a second), {:.2} ms each",
                n as f64 / secs.max(1e-9),
                self.ui_ms
            );
        }
        self.exit.store(code, Ordering::SeqCst);
        self.snapshot = None;
        if let Some(ctx) = self.repaint.get() {
            ctx.send_viewport_cmd(egui::ViewportCommand::Close);
        }
    }

    /// Draws the whole previewer into `ui` and acts on what the user did.
    pub fn ui(&mut self, ui: &mut egui::Ui) {
        let start = Instant::now();
        let ctx = ui.ctx().clone();
        self.attach(&ctx);
        self.poll(&ctx);
        let mut actions = self.shortcuts(ui);
        for file in ui.input(|i| i.raw.dropped_files.clone()) {
            let path = file.path().to_path_buf();
            if !path.as_os_str().is_empty() {
                self.open_any(&path);
            }
        }
        // The status line and messages stay in sight at any window size.
        egui::Panel::bottom("status").show(ui, |ui| self.status_ui(ui));
        egui::Panel::left("controls")
            .resizable(true)
            .default_size(320.0)
            .show(ui, |ui| {
                egui::ScrollArea::vertical()
                    .show(ui, |ui| actions = actions.or(self.side_panel(ui)));
            });
        egui::CentralPanel::default().show(ui, |ui| self.image_panel(ui));
        self.dialog_ui(&ctx);
        super::shortcuts::help_window(&ctx, &mut self.help);
        self.act(actions);
        let ms = self
            .frame_cpu_ms
            .take()
            .unwrap_or(start.elapsed().as_secs_f32() * 1000.0);
        self.frames.0 += 1;
        self.frames.1.get_or_insert(start);
        self.ui_ms = if self.ui_ms == 0.0 {
            ms
        } else {
            0.9 * self.ui_ms + 0.1 * ms
        };
    }

    fn shortcuts(&self, ui: &mut egui::Ui) -> Actions {
        // Keys typed into a text field (a path, a seed) are the field's.
        let typing = ui.ctx().egui_wants_keyboard_input() || self.dialog.is_some();
        super::shortcuts::read(ui, typing)
    }

    fn side_panel(&mut self, ui: &mut egui::Ui) -> Actions {
        let mut actions = Actions::default();
        if let Some(base) = self.base.clone() {
            let before = self.settings.clone();
            let paused = self.worker.is_paused();
            let comparing = self.other.as_ref().map(|_| self.side.lane);
            let context = (paused, self.recent.as_slice(), comparing);
            actions = panels::controls(ui, &mut self.settings, &base, context);
            // egui's number fields (0.37) look for the Escape that took their focus one frame
            // late, and so apply the typed text anyway on the frame after: that frame puts
            // back the values from before the Escape, which cancels the edit as it should.
            if let Some(kept) = self.escaped.take() {
                self.settings = kept;
            }
            // egui drops the focus on Escape before anything is drawn: the field had it last
            // frame.
            if self.typing && ui.input(|i| i.key_pressed(egui::Key::Escape)) {
                self.escaped = Some(before.clone());
            }
            self.typing = ui.ctx().egui_wants_keyboard_input();
            if self.settings != before {
                self.settings_changed();
            }
            ui.separator();
            egui::CollapsingHeader::new("Error against time")
                .default_open(true)
                .show(ui, |ui| self.chart_ui(ui));
        } else {
            ui.horizontal(|ui| actions = panels::open_buttons(ui, &self.recent, "Open a scene…"));
            ui.label(
                "or drop a scene file (.toml), or a snapshot (.png) to restore, onto the window.",
            );
        }
        actions
    }

    fn chart_ui(&self, ui: &mut egui::Ui) {
        match &self.other {
            Some(o) => {
                let (edited, other) = (self.side.lane.name(), o.side.lane.name());
                self.side
                    .chart
                    .show(ui, edited, Some((other, &o.side.chart)));
            }
            None => self.side.chart.show(ui, "now", None),
        }
    }

    fn status_ui(&self, ui: &mut egui::Ui) {
        for lane in Lane::ALL {
            let Some(side) = self.side_of(lane) else {
                continue;
            };
            self.side_status(ui, side, &self.lane_prefix(lane));
        }
        if self.side.frame.is_some() {
            ui.label(format!(
                "UI {:.1} ms/frame · zoom {:.0}% · F1: shortcuts",
                self.ui_ms,
                self.view.shown_zoom() * 100.0
            ));
        }
        if let Some(text) = self.difference_status.as_ref().filter(|_| self.difference) {
            ui.label(text.clone());
        }
        if let Some(p) = &self.inspected {
            ui.label(p.clone());
        }
        if let Some(notice) = &self.notice {
            ui.label(notice.clone());
        }
        if let Some(e) = &self.error {
            ui.colored_label(ui.visuals().error_fg_color, e.clone());
        }
    }

    /// The status of one side, its lines starting with `name`.
    fn side_status(&self, ui: &mut egui::Ui, side: &Side, name: &str) {
        let Some(frame) = &side.frame else { return };
        let paused = self.worker.is_paused();
        let text = panels::status_text(frame, paused).replace('\n', &format!("\n{name}"));
        ui.label(format!("{name}{text}"));
        if paused && frame.generation != side.generation {
            ui.label(format!(
                "{name}paused: the image shows the settings before the last change"
            ));
        }
        let rmse = match frame.estimated_rmse {
            Some(e) => {
                let relative = frame
                    .relative_error
                    .map_or(String::new(), |r| format!(" ({:.2}%)", 100.0 * r));
                format!(" · est. RMSE {e:.4}{relative}")
            }
            // Two passes make an estimate, unless the passes follow one whole pattern.
            None if frame.stats.passes >= 2 && !frame.preview => " · no error estimate".into(),
            None => String::new(),
        };
        let goal = frame.error_goal.map_or(String::new(), |(g, reached)| {
            let when = reached.map_or("not yet".to_string(), |t| {
                format!("reached after {:.1} s", t.as_secs_f64())
            });
            format!(" · goal {:.2}%: {when}", 100.0 * g)
        });
        let first = side.first_image.map_or(String::new(), |d| {
            format!(" · first image {} ms", d.as_millis())
        });
        let (w, h) = frame.full_size;
        let preview = if frame.preview {
            format!(" (preview {}×{})", frame.width, frame.height)
        } else {
            String::new()
        };
        ui.label(format!("{name}{w}×{h}{preview}{rmse}{goal}{first}"));
    }

    fn image_panel(&mut self, ui: &mut egui::Ui) {
        let shown = match (&self.other, self.difference) {
            (Some(_), true) => self.difference_texture.as_ref(),
            _ => self.side_of(Lane::A).and_then(|s| s.texture.as_ref()),
        };
        let Some(texture) = shown.cloned() else {
            ui.centered_and_justified(|ui| ui.label("No image yet"));
            return;
        };
        let Some((w, h)) = self.side_frame(Lane::A).map(|f| f.full_size) else {
            return;
        };
        // A coarse preview is shown at the render's own size.
        let size = Vec2::new(w as f32, h as f32);
        let b = self.side_of(Lane::B).and_then(|s| s.texture.clone());
        let split = b.filter(|_| !self.difference);
        let split = split.as_ref().map(|b| (b, &mut self.divider));
        let pointer = self.view.show(ui, &texture, size, split);
        self.inspected = pointer.hovered.map(|p| {
            let lane = match self.other {
                Some(_) if p.x >= self.divider => Lane::B,
                _ => Lane::A,
            };
            let frame = self.side_of(lane).and_then(|s| s.frame.as_ref());
            frame.map_or(String::new(), |f| {
                format!("{}{}", self.lane_prefix(lane), inspect(f, p))
            })
        });
        if let Some(film) = pointer.clicked {
            self.focus_at(Point2::new(film.x, film.y));
        }
    }

    /// "A: " or "B: " in a comparison; else nothing.
    fn lane_prefix(&self, lane: Lane) -> String {
        match self.other {
            Some(_) => format!("{}: ", lane.name()),
            None => String::new(),
        }
    }

    /// Sets the focus distance to the surface seen at film position `film` (in `[0, 1]^2`,
    /// origin top-left) through the lens centre; a click on the background changes nothing.
    pub fn focus_at(&mut self, film: Point2) {
        let (Some(base), Some(bvh)) = (&self.base, &self.bvh) else {
            return;
        };
        let scene = self.settings.apply(base);
        let cam = &scene.camera;
        // The lens centre's ray is the pinhole ray.
        let ray = cam.ray(
            film,
            scene.settings.aspect(),
            Point2::splat(0.5),
            cam.shutter[0],
        );
        if let Some(found) = bvh.nearest(&ray, f32::INFINITY) {
            self.settings.focus_distance = (ray.at(found.t()) - cam.eye).dot(cam.forward());
            self.settings_changed();
        }
    }

    fn act(&mut self, a: Actions) {
        if a.open {
            self.ask_path(Purpose::Open);
        }
        if let Some(path) = a.open_recent.and_then(|i| self.recent.get(i).cloned()) {
            self.open_any(&path);
        }
        if a.save {
            self.quick_save();
        }
        if a.save_as {
            self.ask_path(Purpose::SaveAs);
        }
        if a.toggle_pause {
            self.toggle_pause();
        }
        if a.help {
            self.help = !self.help;
        }
        if a.error_map {
            self.toggle_error_map();
        }
        if a.restart {
            self.restart();
        }
        if a.fit {
            self.view = ImageView::default();
        }
        if a.actual_size {
            self.view.actual_size();
        }
        if a.compare {
            self.toggle_compare();
        }
        if a.switch_side {
            self.switch_side();
        }
        if a.difference {
            self.toggle_difference();
        }
    }
}

impl eframe::App for Previewer {
    fn ui(&mut self, ui: &mut egui::Ui, frame: &mut eframe::Frame) {
        self.frame_cpu_ms = frame.info().cpu_usage.map(|s| s * 1000.0);
        Previewer::ui(self, ui);
    }
}

/// The scene file a snapshot PNG was made from, and what the PNG records. The file is
/// looked for where the PNG names it, then beside the PNG and in the folder above (a
/// quick save lies in `snapshots/` beside its scene), so a folder moved whole still works.
fn snapshot_scene(png: &Path) -> Result<(PathBuf, crate::output::Snapshot), String> {
    let snapshot = crate::output::read_snapshot(png)?;
    let named = snapshot
        .scene_file
        .clone()
        .filter(|f| !f.is_empty())
        .ok_or("the snapshot does not name its scene file")?;
    let named = PathBuf::from(named);
    let dir = png.parent().unwrap_or(Path::new(""));
    let file = named.file_name().map(PathBuf::from).unwrap_or_default();
    let candidates = [
        named.clone(),
        dir.join(&named),
        dir.join(&file),
        dir.join("..").join(&file),
    ];
    candidates
        .into_iter()
        .find(|c| c.is_file())
        .map(|c| (c, snapshot))
        .ok_or_else(|| {
            format!(
                "its scene file {} is not there, nor beside the snapshot",
                named.display()
            )
        })
}

/// Whether `PENUMBRA_TIMING` asks for the first-image and UI-cost lines on stderr.
fn timing() -> bool {
    std::env::var_os("PENUMBRA_TIMING").is_some()
}

/// A false colour for `t` in `[0, 1]` (clamped): black, purple, orange, pale yellow, like
/// the inferno map, so more error reads brighter.
fn heat(t: f32) -> [u8; 3] {
    const STOPS: [[f32; 3]; 4] = [
        [0.0, 0.0, 0.02],
        [0.47, 0.11, 0.43],
        [0.93, 0.41, 0.14],
        [0.99, 0.99, 0.64],
    ];
    let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) } * 3.0;
    let i = (t as usize).min(2);
    let f = t - i as f32;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    [0, 1, 2].map(|c| ((a[c] + (b[c] - a[c]) * f) * 255.0).round() as u8)
}

/// The pixel at `at` (`[0, 1]^2` of the image): its coordinates, linear RGB and estimated
/// error, as tev shows them.
fn inspect(frame: &Frame, at: egui::Pos2) -> String {
    let x = ((at.x * frame.width as f32) as u32).min(frame.width - 1);
    let y = ((at.y * frame.height as f32) as u32).min(frame.height - 1);
    let i = (y * frame.width + x) as usize;
    let c = frame.linear[i];
    let error = frame
        .pixel_error
        .get(i)
        .map_or(String::new(), |e| format!(" · est. error {e:.4}"));
    format!(
        "pixel ({x}, {y}) · linear RGB ({:.4}, {:.4}, {:.4}){error}",
        c.x, c.y, c.z
    )
}

/// Puts `image` on `texture`, making it the first time.
fn set_texture(ctx: &egui::Context, texture: &mut Option<TextureHandle>, image: egui::ColorImage) {
    // Magnified, pixels stay sharp squares, as an image inspector shows them.
    let options = TextureOptions {
        magnification: egui::TextureFilter::Nearest,
        ..TextureOptions::LINEAR
    };
    match texture {
        Some(t) => t.set(image, options),
        None => *texture = Some(ctx.load_texture("render", image, options)),
    }
}

/// The factor that maps a pixel's difference of `a` and `b` to the heat map's `[0, 1]`:
/// one over three times their estimated errors together. `None` until both have an
/// estimate (two passes) at the same size.
fn difference_scale(a: &Frame, b: &Frame) -> Option<f32> {
    let same = !a.preview && !b.preview && (a.width, a.height) == (b.width, b.height);
    let noise = a.estimated_rmse?.hypot(b.estimated_rmse?) as f32;
    same.then(|| 1.0 / (3.0 * noise).max(1e-12))
}

fn file_stamp(path: &Path) -> Option<FileStamp> {
    let m = std::fs::metadata(path).ok()?;
    Some((m.modified().ok()?, m.len()))
}

/// The settings of no scene, before one is opened.
fn empty_scene() -> Scene {
    scene::parse(
        "[camera]\neye = [0, 0, 1]\nlook_at = [0, 0, 0]\n",
        Path::new("none.toml"),
    )
    .expect("the empty scene is valid")
}

#[cfg(test)]
mod tests {
    use super::heat;

    #[test]
    fn the_heat_map_brightens_with_the_error_and_clamps() {
        let lum = |c: [u8; 3]| 0.2126 * c[0] as f32 + 0.7152 * c[1] as f32 + 0.0722 * c[2] as f32;
        let ramp: Vec<f32> = (0..=20).map(|i| lum(heat(i as f32 / 20.0))).collect();
        assert!(ramp.windows(2).all(|w| w[1] > w[0]), "{ramp:?}");
        assert_eq!(heat(0.0), [0, 0, 5]);
        assert_eq!(heat(1.0), [252, 252, 163]);
        assert_eq!(heat(7.0), heat(1.0));
        assert_eq!(heat(f32::NAN), heat(0.0));
    }
}
