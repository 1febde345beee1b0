//! The previewer's UI logic, driven through egui_kittest without a window: sliders found by
//! their accessible labels change the settings and restart the worker; the status line
//! counts passes; a broken scene shows its error and keeps the last image.
#![cfg(feature = "gui")]

use egui::accesskit::Role;
use egui_kittest::kittest::{NodeT, Queryable};
use egui_kittest::Harness;
use penumbra::app::Previewer;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicU8;
use std::sync::Arc;
use std::time::{Duration, Instant};

const SCENE: &str = r#"
[render]
width = 64
height = 48
samples = 6
[camera]
eye = [0, 1, 5]
look_at = [0, 1, 0]
[materials.floor]
[materials.chrome]
reflect = 0.9
spread = 0.05
[[lights]]
center = [0, 5, 0]
radius = 0.5
intensity = 60
[[spheres]]
center = [0, 1, 0]
radius = 1
material = "chrome"
[[triangles]]
vertices = [[-4, 0, -4], [-4, 0, 4], [4, 0, 4]]
material = "floor"
"#;

/// `scene.toml` holding `src`, in a scratch folder removed when the value is dropped.
struct SceneFile {
    path: PathBuf,
    _dir: tempfile::TempDir,
}

impl std::ops::Deref for SceneFile {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.path
    }
}

impl AsRef<Path> for SceneFile {
    fn as_ref(&self) -> &Path {
        &self.path
    }
}

fn scene_file(tag: &str, src: &str) -> SceneFile {
    let prefix = format!("penumbra-ui-{tag}-");
    let dir = tempfile::Builder::new().prefix(&prefix).tempdir().unwrap();
    let path = dir.path().join("scene.toml");
    std::fs::write(&path, src).unwrap();
    SceneFile { path, _dir: dir }
}

fn harness(path: &Path) -> Harness<'static, Previewer> {
    let mut app = new_app();
    app.open(path);
    harness_of(app, 0.25)
}

fn new_app() -> Previewer {
    Previewer::new(2, None, Arc::new(AtomicU8::new(0)))
}

/// A window over `app` whose frames are `step_dt` seconds apart.
fn harness_of(app: Previewer, step_dt: f32) -> Harness<'static, Previewer> {
    Harness::builder()
        .with_size(egui::vec2(1100.0, 700.0))
        .with_step_dt(step_dt)
        .build_ui_state(|ui, app: &mut Previewer| app.ui(ui), app)
}

/// Steps the UI until `done` holds (up to 20 s of real time).
fn step_until(h: &mut Harness<'static, Previewer>, done: impl Fn(&Previewer) -> bool) {
    let start = Instant::now();
    while !done(h.state()) {
        assert!(start.elapsed() < Duration::from_secs(20), "timed out");
        h.step();
        std::thread::sleep(Duration::from_millis(2));
    }
    h.step();
}

#[test]
fn slider_changes_settings_generation_and_restarts_the_worker() {
    let path = scene_file("slider", SCENE);
    let mut h = harness(&path);
    step_until(&mut h, |a| a.frame().is_some_and(|f| f.stats.passes == 6));
    let generation = h.state().generation();
    h.get_by_role_and_label(Role::Slider, "Light 1 radius")
        .set_value_accesskit(0.2);
    h.step();
    assert_eq!(h.state().settings.light_radii[0], 0.2);
    assert_eq!(
        h.state().generation(),
        generation + 1,
        "a radius change restarts"
    );
    step_until(&mut h, |a| {
        a.frame()
            .is_some_and(|f| f.generation == generation + 1 && f.stats.passes == 6)
    });

    // Exposure is display only: no restart.
    h.get_by_role_and_label(Role::Slider, "Exposure (stops)")
        .set_value_accesskit(1.0);
    h.step();
    assert_eq!(h.state().settings.exposure_stops, 1.0);
    assert_eq!(h.state().generation(), generation + 1);

    // An out-of-range value is clamped, not passed on.
    h.get_by_role_and_label(Role::Slider, "Spread ×")
        .set_value_accesskit(1e9);
    h.step();
    assert!(h.state().settings.spread_scale <= penumbra::settings::MAX_MULTIPLIER);
}

#[test]
fn status_line_reports_the_pass_count() {
    let path = scene_file("status", SCENE);
    let mut h = harness(&path);
    step_until(&mut h, |a| a.frame().is_some_and(|f| f.stats.passes == 6));
    h.get_by_label_contains("pass 6 / 6 (done)");
}

#[test]
fn a_broken_scene_shows_its_error_and_keeps_the_last_image() {
    let path = scene_file("broken", SCENE);
    let mut h = harness(&path);
    step_until(&mut h, |a| a.frame().is_some_and(|f| f.stats.passes == 6));
    std::fs::write(&path, SCENE.replace("radius = 1\n", "radius = -1\n")).unwrap();
    h.state_mut().open(&path);
    step_until(&mut h, |a| a.error().is_some());
    let shown = h.state().error().expect("the error is shown").to_string();
    assert!(
        shown.contains("scene.toml:19:10: spheres[0].radius"),
        "{shown}"
    );
    h.get_by_label_contains("spheres[0].radius");
    assert!(h.state().frame().is_some(), "the last good image stays");
}

#[test]
fn a_snapshot_is_reproduced_by_render_settings_from() {
    let path = scene_file("reproduce", SCENE);
    let mut h = harness(&path);
    step_until(&mut h, |a| a.frame().is_some());
    {
        let app = h.state_mut();
        app.settings.light_radii[0] = 0.3;
        app.settings.spread_scale = 2.0;
        app.settings.exposure_stops = 0.5;
        app.settings.seed = 11;
        app.settings_changed();
    }
    let generation = h.state().generation();
    step_until(&mut h, |a| {
        a.frame()
            .is_some_and(|f| f.generation == generation && f.stats.passes == 6)
    });
    let dir = path.parent().unwrap();
    let snap = dir.join("snap.png");
    h.state().save_snapshot(&snap).unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_penumbra"))
        .args([
            "render",
            "scene.toml",
            "-o",
            "again.png",
            "--settings-from",
            "snap.png",
        ])
        .current_dir(dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let a = image::open(&snap).unwrap().into_rgb8();
    let b = image::open(dir.join("again.png")).unwrap().into_rgb8();
    assert_eq!(
        a.as_raw(),
        b.as_raw(),
        "the CLI reproduces the previewer's image exactly"
    );
}

#[test]
fn values_beyond_a_slider_range_are_kept_not_clamped_by_showing_it() {
    // 10000 samples and depth 30 lie past the sliders' ranges (4096, 16): drawing the panel
    // must neither change them nor restart the render.
    let src = SCENE.replace("samples = 6", "samples = 10000\nmax_depth = 30");
    let path = scene_file("beyond", &src);
    let mut h = harness(&path);
    step_until(&mut h, |a| !a.is_loading() && a.generation() > 0);
    let generation = h.state().generation();
    for _ in 0..5 {
        h.step();
    }
    assert_eq!(
        (h.state().settings.samples, h.state().settings.max_depth),
        (10000, 30)
    );
    assert_eq!(h.state().generation(), generation);
}

#[test]
fn clicking_the_image_focuses_on_the_surface_under_the_cursor() {
    // The image centre looks from z = 5 straight at the chrome sphere of radius 1 around
    // (0, 1, 0): its front is 4 units away along the view direction.
    let path = scene_file("focus", SCENE);
    let mut h = harness(&path);
    step_until(&mut h, |a| a.frame().is_some());
    let generation = h.state().generation();
    h.state_mut()
        .focus_at(penumbra::math::Point2::new(0.5, 0.5));
    assert!(
        (h.state().settings.focus_distance - 4.0).abs() < 1e-3,
        "{}",
        h.state().settings.focus_distance
    );
    assert_eq!(
        h.state().generation(),
        generation + 1,
        "refocusing restarts the render"
    );
    // A click on the background (above the sphere, into the sky) leaves the focus alone.
    h.state_mut()
        .focus_at(penumbra::math::Point2::new(0.5, 0.01));
    assert!((h.state().settings.focus_distance - 4.0).abs() < 1e-3);
}

#[test]
fn a_changed_scene_file_reloads_and_keeps_what_the_user_set() {
    let path = scene_file("reload", SCENE);
    let mut h = harness(&path);
    step_until(&mut h, |a| a.frame().is_some());
    h.state_mut().settings.spreads[0] = 0.3; // chrome, set by the user
    h.state_mut().settings_changed();
    let generation = h.state().generation();
    std::fs::write(&path, SCENE.replace("radius = 0.5", "radius = 0.75")).unwrap();
    step_until(&mut h, |a| a.generation() > generation && !a.is_loading());
    assert_eq!(
        h.state().settings.light_radii[0],
        0.75,
        "the file's new radius is taken"
    );
    assert_eq!(
        h.state().settings.spreads[0],
        0.3,
        "the user's spread survives the reload"
    );
}

#[test]
fn ctrl_s_saves_at_once_to_the_next_free_snapshot_name() {
    // No dialog (none can open without a desktop portal): the next free number under
    // snapshots/ beside the scene, and the path in the notice.
    let path = scene_file("quicksave", SCENE);
    let dir = path.parent().unwrap().join("snapshots");
    let _ = std::fs::remove_dir_all(&dir);
    let mut h = harness(&path);
    step_until(&mut h, |a| a.frame().is_some_and(|f| f.stats.passes == 6));
    for n in 1..=2 {
        h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::S);
        h.step();
        let want = dir.join(format!("scene-{n:04}.png"));
        assert!(want.is_file(), "{} after Ctrl+S number {n}", want.display());
        let notice = h.state().notice().unwrap_or_default().to_string();
        assert_eq!(notice, format!("saved {}", want.display()));
    }
    // The button does the same; Ctrl+Shift+S is the dialog's, not a quick save.
    h.get_by_label("Save snapshot").click();
    h.step();
    assert!(dir.join("scene-0003.png").is_file());
    let snapshot = penumbra::output::read_snapshot(&dir.join("scene-0001.png")).unwrap();
    assert_eq!(snapshot.passes, Some(6));
    assert_eq!(
        std::fs::read_dir(&dir).unwrap().count(),
        3,
        "no temporaries left"
    );
}

#[test]
fn a_scene_that_fails_its_first_load_is_watched_and_loads_once_fixed() {
    let broken = SCENE.replace("radius = 1\n", "radius = -1\n");
    let path = scene_file("fixlater", &broken);
    let mut h = harness(&path);
    step_until(&mut h, |a| a.error().is_some());
    assert_eq!(h.state().generation(), 0, "nothing to render yet");
    std::fs::write(&path, SCENE).unwrap();
    step_until(&mut h, |a| a.frame().is_some());
    assert!(
        h.state().error().is_none(),
        "the fixed scene clears the error"
    );
}

#[test]
fn an_edit_wakes_an_idle_window_without_any_input() {
    // The watcher's thread asks for the repaint: a window with no events at all (no
    // repaint of its own pending) still reloads within a second.
    let path = scene_file("idle", SCENE);
    let mut h = harness(&path);
    step_until(&mut h, |a| a.frame().is_some_and(|f| f.stats.passes == 6));
    // Idle: nothing left to draw. On a loaded machine a late message (the worker's last, or
    // the watcher's of the file's creation) can ask for more frames after the last pass's:
    // three frames were once not enough (a CI run beside two builds). So wait for the quiet.
    let quiet = Instant::now();
    loop {
        h.step();
        if !h.ctx.has_requested_repaint() {
            break;
        }
        assert!(
            quiet.elapsed() < Duration::from_secs(10),
            "the window never went idle"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    let generation = h.state().generation();
    std::fs::write(&path, SCENE.replace("radius = 0.5", "radius = 0.6")).unwrap();
    let written = Instant::now();
    while !h.ctx.has_requested_repaint() {
        assert!(
            written.elapsed() < Duration::from_secs(1),
            "no repaint asked for within 1 s of the edit"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    step_until(&mut h, |a| a.generation() > generation && !a.is_loading());
    assert_eq!(h.state().settings.light_radii[0], 0.6);
}

/// A file dropped from a file manager.
#[derive(Debug)]
struct Dropped(std::path::PathBuf);

impl egui::DroppedFile for Dropped {
    fn path(&self) -> &Path {
        &self.0
    }

    fn bytes(&self) -> Result<Vec<u8>, String> {
        std::fs::read(&self.0).map_err(|e| e.to_string())
    }
}

/// Drops `path` onto the window.
fn drop_file(h: &mut Harness<'static, Previewer>, path: &Path) {
    h.input_mut()
        .dropped_files
        .push(Arc::new(Dropped(path.to_path_buf())));
    h.step();
}

#[test]
fn dropping_a_snapshot_restores_its_scene_and_settings() {
    let path = scene_file("dropsnap", SCENE);
    let dir = path.parent().unwrap().to_path_buf();
    let _ = std::fs::remove_dir_all(dir.join("snapshots"));
    let mut h = harness(&path);
    step_until(&mut h, |a| a.frame().is_some());
    h.state_mut().settings.light_radii[0] = 0.3;
    h.state_mut().settings.seed = 5;
    h.state_mut().settings_changed();
    let wanted = h.state().settings.clone();
    let generation = h.state().generation();
    step_until(&mut h, |a| {
        a.frame().is_some_and(|f| f.generation == generation)
    });
    h.state_mut().quick_save();
    let snap = dir.join("snapshots/scene-0001.png");
    assert!(snap.is_file());
    // Another scene is open when the snapshot is dropped.
    let other = scene_file(
        "dropsnap-other",
        &SCENE.replace("samples = 6", "samples = 3"),
    );
    h.state_mut().open(&other);
    step_until(&mut h, |a| a.settings.samples == 3 && !a.is_loading());
    drop_file(&mut h, &snap);
    step_until(&mut h, |a| !a.is_loading() && a.settings == wanted);
    let notice = h.state().notice().unwrap_or_default().to_string();
    assert_eq!(notice, "restored the settings of scene-0001.png");
    // Edited since: still restored, saying how the scene differs.
    std::fs::write(&path, SCENE.replace("intensity = 60", "intensity = 61")).unwrap();
    drop_file(&mut h, &snap);
    step_until(&mut h, |a| {
        a.notice()
            .is_some_and(|n| n.contains("the image will differ"))
    });
    let notice = h.state().notice().unwrap().to_string();
    assert!(
        notice.contains("the scene file scene.toml has changed"),
        "{notice}"
    );
}

#[test]
fn dropping_a_png_penumbra_did_not_write_says_so() {
    let path = scene_file("dropforeign", SCENE);
    let png = path.with_file_name("plain.png");
    image::RgbImage::new(4, 4).save(&png).unwrap();
    let mut h = harness(&path);
    step_until(&mut h, |a| a.frame().is_some());
    drop_file(&mut h, &png);
    let shown = h.state().error().unwrap_or_default().to_string();
    assert!(
        shown.contains("plain.png: no `penumbra.settings` text chunk: not a penumbra snapshot"),
        "{shown}"
    );
    assert!(h.state().frame().is_some(), "the open scene stays");
}

/// A previewer that never asks the system for a dialog (none can open here anyway).
fn harness_own_dialogs(path: &Path) -> Harness<'static, Previewer> {
    let mut h = harness(path);
    h.state_mut().use_own_dialogs("turned off for the test");
    h
}

#[test]
fn without_a_system_dialog_open_asks_for_the_path_itself_and_says_why() {
    let path = scene_file("owndialog", SCENE);
    let other = scene_file(
        "owndialog-other",
        &SCENE.replace("samples = 6", "samples = 2"),
    );
    let mut h = harness_own_dialogs(&path);
    step_until(&mut h, |a| a.frame().is_some());
    h.key_press(egui::Key::Space);
    h.step();
    assert!(h.state().is_paused(), "Space pauses");
    h.key_press(egui::Key::Space);
    h.step();
    assert!(!h.state().is_paused(), "and resumes");
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::O);
    h.step();
    h.step();
    assert!(
        h.state().dialog().is_some(),
        "the window's own dialog is open"
    );
    h.get_by_label_contains("No system file dialog: turned off for the test");
    h.get_by_label("scene.toml");
    // Escape closes it without a change.
    h.key_press(egui::Key::Escape);
    h.step();
    assert!(h.state().dialog().is_none());
    // A typed path and Enter open it; Space in the field types, it does not pause.
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::O);
    h.step();
    h.step();
    let field = h.get_by_role(Role::TextInput);
    field.focus();
    h.step();
    h.key_press(egui::Key::Space);
    h.step();
    assert!(
        !h.state().is_paused(),
        "Space in a text field does not pause"
    );
    h.get_by_role(Role::TextInput)
        .type_text(&other.display().to_string());
    h.step();
    h.key_press(egui::Key::Enter);
    h.step();
    step_until(&mut h, |a| a.settings.samples == 2 && !a.is_loading());
    assert!(h.state().dialog().is_none());
}

#[test]
fn without_a_system_dialog_save_as_takes_the_offered_name() {
    let path = scene_file("ownsave", SCENE);
    let dir = path.parent().unwrap().to_path_buf();
    let want = dir.join("scene-6spp.png");
    let _ = std::fs::remove_file(&want);
    let mut h = harness_own_dialogs(&path);
    step_until(&mut h, |a| a.frame().is_some_and(|f| f.stats.passes == 6));
    h.key_press_modifiers(
        egui::Modifiers::COMMAND | egui::Modifiers::SHIFT,
        egui::Key::S,
    );
    h.step();
    h.step();
    h.key_press(egui::Key::Enter);
    h.step();
    assert!(want.is_file(), "saved under the offered name");
    assert_eq!(
        h.state().notice().unwrap_or_default(),
        format!("saved {}", want.display())
    );
}

#[test]
fn recent_files_are_kept_listed_and_reopened() {
    let a = scene_file("recent-a", SCENE);
    let b = scene_file("recent-b", &SCENE.replace("samples = 6", "samples = 3"));
    let list = a.with_file_name("recent");
    let _ = std::fs::remove_file(&list);
    let mut app = new_app();
    app.remember_recent_in(&list);
    app.open(&a);
    let mut h = harness_of(app, 0.25);
    step_until(&mut h, |s| s.frame().is_some());
    h.state_mut().open(&b);
    step_until(&mut h, |s| s.settings.samples == 3 && !s.is_loading());
    assert_eq!(
        h.state().recent(),
        [b.to_path_buf(), a.to_path_buf()],
        "newest first"
    );
    // A new window reads the list, and its Recent menu opens an entry.
    let mut app = new_app();
    app.remember_recent_in(&list);
    let mut h = harness_of(app, 0.25);
    h.step();
    h.get_by_label("Recent").click();
    h.step();
    h.step();
    h.get_by_label(&a.display().to_string()).click();
    h.step();
    step_until(&mut h, |s| s.frame().is_some() && s.settings.samples == 6);
}

#[test]
fn keys_restart_fit_and_list_the_shortcuts_but_not_while_typing() {
    let path = scene_file("keys", SCENE);
    let mut h = harness(&path);
    step_until(&mut h, |a| a.frame().is_some());
    let generation = h.state().generation();
    h.key_press(egui::Key::R);
    h.step();
    assert_eq!(h.state().generation(), generation + 1, "R restarts");
    h.key_press(egui::Key::F1);
    h.step();
    h.step();
    h.get_by_label("show or hide these shortcuts");
    h.get_by_label("Ctrl+Shift+S");
    // Typing into the seed's field: R is a character there, not a restart.
    let generation = h.state().generation();
    h.get_by_role_and_label(Role::SpinButton, "Seed").focus();
    h.step();
    h.key_press(egui::Key::R);
    h.step();
    assert_eq!(h.state().generation(), generation);
}

#[test]
fn every_material_with_a_lobe_has_a_spread_that_a_double_click_resets() {
    // Frosted glass (transmission, no reflection) gets a slider too.
    let src = SCENE.replace(
        "[materials.floor]",
        "[materials.frosted]\ntransmit = 0.9\nspread = 0.2\n[materials.floor]",
    );
    let path = scene_file("lobes", &src);
    let mut app = new_app();
    app.open(&path);
    // Frames 50 ms apart, so two clicks fall within the 0.3 s of a double-click.
    let mut h = harness_of(app, 0.05);
    step_until(&mut h, |a| a.frame().is_some());
    h.get_by_role_and_label(Role::Slider, "Spread frosted (rad)")
        .set_value_accesskit(0.6);
    h.step();
    let i = h.state().settings.spreads.iter().position(|&s| s == 0.6);
    assert!(i.is_some(), "{:?}", h.state().settings.spreads);
    // A double-click: two clicks in one frame (they also move the slider; the reset
    // comes after).
    let slider = h.get_by_role_and_label(Role::Slider, "Spread frosted (rad)");
    slider.click();
    slider.click();
    h.step();
    assert_eq!(
        h.state().settings.spreads[i.unwrap()],
        0.2,
        "the file's value"
    );
}

#[test]
fn the_status_line_names_the_pixel_under_the_pointer() {
    let path = scene_file("inspect", SCENE);
    let mut h = harness(&path);
    step_until(&mut h, |a| a.frame().is_some_and(|f| f.stats.passes == 6));
    // The image fills the central panel, fitted: its centre is the panel's.
    h.hover_at(egui::pos2(720.0, 330.0));
    h.step();
    h.step();
    h.get_by_label_contains("· linear RGB (");
    h.get_by_label_contains(") · est. error ");
    h.get_by_label_contains("zoom ");
}

#[test]
fn the_chart_keeps_the_curve_of_the_settings_before_a_change() {
    let path = scene_file("chart", &SCENE.replace("samples = 6", "samples = 12"));
    let mut h = harness(&path);
    step_until(&mut h, |a| a.frame().is_some_and(|f| f.stats.passes == 12));
    h.get_by_label("Error against time");
    assert_eq!(
        h.state().chart().current_points(),
        11,
        "a point per pass after the first"
    );
    h.get_by_role_and_label(Role::Slider, "Light 1 radius")
        .set_value_accesskit(0.2);
    h.step();
    let generation = h.state().generation();
    step_until(&mut h, |a| {
        a.frame()
            .is_some_and(|f| f.generation == generation && f.stats.passes == 12)
    });
    assert_eq!(h.state().chart().kept_labels(), ["light_radii [0.5]"]);
}

#[test]
fn an_error_goal_set_in_the_window_stops_the_render_and_says_when() {
    let path = scene_file("goal", &SCENE.replace("samples = 6", "samples = 100000"));
    let mut h = harness(&path);
    step_until(&mut h, |a| a.frame().is_some_and(|f| f.stats.passes >= 2));
    h.state_mut().settings.error_goal_percent = 20.0;
    h.state_mut().settings_changed();
    step_until(&mut h, |a| {
        a.frame()
            .is_some_and(|f| f.error_goal.is_some_and(|(_, reached)| reached.is_some()))
    });
    h.get_by_label_contains("goal 20.00%: reached after");
    let passes = h.state().frame().unwrap().stats.passes;
    assert!(passes < 100000);
}

#[test]
fn e_shows_the_error_map_and_noise_from_isolates_an_effect() {
    let path = scene_file("errormap", SCENE);
    let mut h = harness(&path);
    step_until(&mut h, |a| a.frame().is_some_and(|f| f.stats.passes == 6));
    h.key_press(egui::Key::E);
    h.step();
    assert!(h.state().shows_error_map());
    h.get_by_label("Error map").click();
    h.step();
    assert!(!h.state().shows_error_map(), "the button toggles back");
    // Noise from the light alone: a restart, and the status line keeps its rays by kind.
    let generation = h.state().generation();
    h.state_mut().settings.noise_from = "light".into();
    h.state_mut().settings_changed();
    assert_eq!(h.state().generation(), generation + 1);
    step_until(&mut h, |a| {
        a.frame()
            .is_some_and(|f| f.generation == generation + 1 && f.stats.passes == 6)
    });
    h.get_by_label_contains("Mrays/s: camera");
}

#[test]
fn the_adaptive_checkbox_restarts_and_the_status_counts_samples_per_pixel() {
    let path = scene_file("adaptive", &SCENE.replace("samples = 6", "samples = 24"));
    let mut h = harness(&path);
    step_until(&mut h, |a| a.frame().is_some_and(|f| f.stats.passes == 24));
    assert!(
        h.query_by_label_contains("samples/pixel").is_none(),
        "every pixel, every pass"
    );
    let generation = h.state().generation();
    h.get_by_label("Adaptive sampling").click();
    h.step();
    assert!(h.state().settings.adaptive);
    assert_eq!(h.state().generation(), generation + 1, "a restart");
    step_until(&mut h, |a| {
        a.frame()
            .is_some_and(|f| f.generation == generation + 1 && f.stats.passes == 24)
    });
    // A first pass of 8 samples a pixel, then 23 that take about one a pixel in all, some
    // pixels more and some fewer.
    let frame = h.state().frame().unwrap();
    let per_pixel = frame.stats.rays.camera as f64 / (64.0 * 48.0);
    assert!(
        (16.0..48.0).contains(&per_pixel) && per_pixel != 24.0,
        "{per_pixel}"
    );
    h.get_by_label_contains(&format!("· {per_pixel:.1} samples/pixel (adaptive)"));
}

#[test]
fn unticking_the_error_estimate_restarts_without_one_and_turns_adaptive_off() {
    let path = scene_file("estimate", SCENE);
    let mut h = harness(&path);
    step_until(&mut h, |a| a.frame().is_some_and(|f| f.stats.passes == 6));
    h.get_by_label_contains("· est. RMSE");
    h.get_by_label("Adaptive sampling").click();
    h.step();
    assert!(h.state().settings.adaptive);
    let generation = h.state().generation();
    h.get_by_label("Error estimate").click();
    h.step();
    let s = &h.state().settings;
    assert!(
        !s.error_estimate && !s.adaptive,
        "adaptive sampling goes with it"
    );
    assert_eq!(h.state().generation(), generation + 1, "a restart");
    step_until(&mut h, |a| {
        a.frame()
            .is_some_and(|f| f.generation == generation + 1 && f.stats.passes == 6)
    });
    assert_eq!(h.state().frame().unwrap().estimated_rmse, None);
    h.get_by_label_contains("· no error estimate");
    assert!(h.query_by_label_contains("est. RMSE").is_none());
    let adaptive = h.get_by_label("Adaptive sampling");
    assert!(adaptive.accesskit_node().is_disabled(), "greyed out");
}

#[test]
fn a_lowered_target_and_a_change_while_paused_show_in_the_status() {
    let path = scene_file("target", SCENE);
    let mut h = harness(&path);
    step_until(&mut h, |a| a.frame().is_some_and(|f| f.stats.passes == 6));
    h.state_mut().settings.samples = 3;
    h.state_mut().settings_changed();
    step_until(&mut h, |a| a.frame().is_some_and(|f| f.target == 3));
    h.get_by_label_contains("pass 6 / 3 (done)");
    h.key_press(egui::Key::Space);
    h.step();
    h.state_mut().settings.light_radii[0] = 0.3;
    h.state_mut().settings_changed();
    h.step();
    h.get_by_label("paused: the image shows the settings before the last change");
}

#[test]
fn b_compares_two_settings_side_by_side_at_equal_time() {
    use penumbra::driver::Lane;
    let path = scene_file("compare", &SCENE.replace("samples = 6", "samples = 8"));
    let mut h = harness(&path);
    step_until(&mut h, |a| a.frame().is_some_and(|f| f.stats.passes == 8));
    h.key_press(egui::Key::B);
    h.step();
    assert!(h.state().comparing());
    assert_eq!(h.state().edited_side(), Lane::B, "the controls edit B");
    // B gets a smaller light; A keeps the file's. Both render again from pass 0.
    h.get_by_role_and_label(Role::Slider, "Light 1 radius")
        .set_value_accesskit(0.1);
    h.step();
    assert_eq!(h.state().side_settings(Lane::A).unwrap().light_radii, [0.5]);
    assert_eq!(h.state().side_settings(Lane::B).unwrap().light_radii, [0.1]);
    let b_generation = h.state().generation();
    step_until(&mut h, |a| {
        let done = |l| a.side_frame(l).is_some_and(|f| f.stats.passes == 8);
        done(Lane::A) && done(Lane::B) && a.frame().unwrap().generation == b_generation
    });
    let (a, b) = (
        h.state().side_frame(Lane::A).unwrap(),
        h.state().side_frame(Lane::B).unwrap(),
    );
    assert_ne!(a.linear, b.linear, "the sides render their own settings");
    // Each side has its own line in the status and its own curve in the chart.
    h.get_by_label_contains("A: pass 8 / 8");
    h.get_by_label_contains("B: pass 8 / 8");
    assert_eq!(h.state().chart().current_points(), 7);
    // The pointer over the right half inspects B, over the left half A.
    h.hover_at(egui::pos2(900.0, 330.0));
    h.step();
    h.step();
    h.get_by_label_contains("B: pixel (");
    // D shows the difference with its RMS; X edits A again; B ends the comparison.
    h.key_press(egui::Key::D);
    h.step();
    assert!(h.state().shows_difference());
    h.get_by_label_contains("difference A − B: RMS ");
    h.key_press(egui::Key::X);
    h.step();
    assert_eq!(h.state().edited_side(), Lane::A);
    assert_eq!(h.state().settings.light_radii, [0.5]);
    h.get_by_label("A/B compare").click();
    h.step();
    assert!(!h.state().comparing() && !h.state().shows_difference());
    assert!(h.state().side_frame(Lane::B).is_none());
    assert_eq!(h.state().edited_side(), Lane::A);
}

#[test]
fn the_divider_follows_a_drag_and_stays_on_the_image() {
    let path = scene_file("divider", SCENE);
    let mut h = harness(&path);
    step_until(&mut h, |a| a.frame().is_some_and(|f| f.stats.passes == 6));
    h.state_mut().toggle_compare();
    step_until(&mut h, |a| {
        a.side_frame(penumbra::driver::Lane::B)
            .is_some_and(|f| !f.preview)
    });
    assert_eq!(h.state().divider(), 0.5);
    let drag = |h: &mut Harness<'static, Previewer>, by: f32| {
        let from = h.get_by_label("A/B divider").rect().center();
        h.hover_at(from);
        h.step();
        h.drag_at(from);
        h.step();
        for i in 1..=4 {
            h.hover_at(from + egui::vec2(by * i as f32 / 4.0, 0.0));
            h.step();
        }
        h.drop_at(from + egui::vec2(by, 0.0));
        h.step();
    };
    let generation = h.state().generation();
    drag(&mut h, -100.0);
    let moved = h.state().divider();
    assert!(moved < 0.45 && moved > 0.05, "divider at {moved}");
    assert_eq!(
        h.state().generation(),
        generation,
        "moving the divider restarts nothing"
    );
    assert!(
        h.state().settings.focus_distance
            == h.state()
                .side_settings(penumbra::driver::Lane::A)
                .unwrap()
                .focus_distance,
        "nor focuses"
    );
    // Far past the image's left edge, it stops at the edge.
    drag(&mut h, -2000.0);
    assert_eq!(h.state().divider(), 0.0);
}

#[test]
fn a_typed_value_applies_on_enter_and_escape_cancels_it() {
    let path = scene_file("typed", SCENE);
    let mut h = harness(&path);
    step_until(&mut h, |a| a.frame().is_some());
    let generation = h.state().generation();
    let type_into_seed = |h: &mut Harness<'static, Previewer>, text: &str, key: egui::Key| {
        h.get_by_role_and_label(Role::SpinButton, "Seed").focus();
        h.step();
        h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::A);
        h.step();
        h.get_by_role_and_label(Role::SpinButton, "Seed")
            .type_text(text);
        h.step();
        assert_eq!(h.state().settings.seed, 0, "nothing applies while typing");
        assert_eq!(h.state().generation(), generation);
        h.key_press(key);
        h.step();
        h.step();
    };
    type_into_seed(&mut h, "42", egui::Key::Escape);
    assert_eq!(h.state().settings.seed, 0, "Escape drops the typed 42");
    assert_eq!(h.state().generation(), generation);
    type_into_seed(&mut h, "42", egui::Key::Enter);
    assert_eq!(h.state().settings.seed, 42, "Enter applies it");
    assert_eq!(h.state().generation(), generation + 1, "once, restarting");
}
