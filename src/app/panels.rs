//! The side panel: one control per [`Settings`] field, all live, with ranges that cannot
//! produce an invalid render, plus the status line text.
//!
//! Every control writes straight into the `Settings` value it is given; the caller compares
//! before and after and decides whether the change restarts the render.

use crate::driver::{Frame, Lane};
use crate::ranges::{Bound, Count};
use crate::sampling::SamplerKind;
use crate::scene::Scene;
use crate::settings::{Settings, RESOLUTION_SCALES};
use egui::{ComboBox, Slider, SliderClamping};
use std::time::Duration;

/// Buttons the panel offers, reported back to the caller.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Actions {
    /// Open a scene file.
    pub open: bool,
    /// Save a snapshot at once, to the next free name under `snapshots/` beside the scene.
    pub save: bool,
    /// Save a snapshot where the system's file dialog says.
    pub save_as: bool,
    /// Toggle pause.
    pub toggle_pause: bool,
    /// Restart the render from pass 0.
    pub restart: bool,
    /// Fit the image to the window.
    pub fit: bool,
    /// Show the image at 1:1 pixels.
    pub actual_size: bool,
    /// Open this entry of the recent files.
    pub open_recent: Option<usize>,
    /// Show or hide the shortcuts.
    pub help: bool,
    /// Show the error heat map instead of the image, or back.
    pub error_map: bool,
    /// Start or end an A/B comparison.
    pub compare: bool,
    /// Make the controls edit the other side of the comparison.
    pub switch_side: bool,
    /// Show the difference of the two sides, or the sides again.
    pub difference: bool,
}

impl Actions {
    /// What either asked for.
    pub fn or(self, b: Actions) -> Actions {
        Actions {
            open: self.open || b.open,
            save: self.save || b.save,
            save_as: self.save_as || b.save_as,
            toggle_pause: self.toggle_pause || b.toggle_pause,
            restart: self.restart || b.restart,
            fit: self.fit || b.fit,
            actual_size: self.actual_size || b.actual_size,
            open_recent: self.open_recent.or(b.open_recent),
            help: self.help || b.help,
            error_map: self.error_map || b.error_map,
            compare: self.compare || b.compare,
            switch_side: self.switch_side || b.switch_side,
            difference: self.difference || b.difference,
        }
    }
}

/// The Open button with its recent files beside it.
pub fn open_buttons(ui: &mut egui::Ui, recent: &[std::path::PathBuf], label: &str) -> Actions {
    let mut actions = Actions {
        open: ui.button(label).on_hover_text("Ctrl+O").clicked(),
        ..Actions::default()
    };
    if !recent.is_empty() {
        ui.menu_button("Recent", |ui| {
            for (i, path) in recent.iter().enumerate() {
                if ui.button(path.display().to_string()).clicked() {
                    actions.open_recent = Some(i);
                    ui.close();
                }
            }
        });
    }
    actions
}

/// Draws the file and render controls for `scene` into `ui`, editing `settings` (in an
/// A/B comparison, `comparing` names the side they edit).
pub fn controls(
    ui: &mut egui::Ui,
    settings: &mut Settings,
    scene: &Scene,
    (paused, recent, comparing): (bool, &[std::path::PathBuf], Option<Lane>),
) -> Actions {
    let mut actions = Actions::default();
    ui.horizontal(|ui| {
        actions = open_buttons(ui, recent, "Open…");
        actions.save = ui
            .button("Save snapshot")
            .on_hover_text("Ctrl+S: to snapshots/ beside the scene, no dialog")
            .clicked();
        actions.save_as = ui
            .button("Save as…")
            .on_hover_text("Ctrl+Shift+S")
            .clicked();
    });
    ui.horizontal(|ui| {
        let label = if paused { "Resume" } else { "Pause" };
        actions.toggle_pause = ui.button(label).on_hover_text("Space").clicked();
        actions.restart = ui.button("Restart").on_hover_text("R").clicked();
        actions.fit = ui.button("Fit").on_hover_text("F").clicked();
        actions.actual_size = ui.button("1:1").on_hover_text("1").clicked();
        actions.help = ui.button("Shortcuts").on_hover_text("F1").clicked();
    });
    ui.horizontal(|ui| {
        actions.error_map = ui
            .button("Error map")
            .on_hover_text("E: each pixel's estimated error as false colour (bright = 3x the image's RMSE), or the image again")
            .clicked();
        actions.compare = ui
            .selectable_label(comparing.is_some(), "A/B compare")
            .on_hover_text("B: render a second side with settings of its own beside this one, at equal time; again to end it")
            .clicked();
    });
    if let Some(edited) = comparing {
        ui.horizontal(|ui| {
            ui.label("Controls edit");
            for lane in Lane::ALL {
                let chosen = ui.selectable_label(edited == lane, lane.name()).on_hover_text("X");
                actions.switch_side |= chosen.clicked() && edited != lane;
            }
            actions.difference = ui
                .button("Difference")
                .on_hover_text("D: |A − B| per pixel as false colour (bright = 3x the noise of both), or the sides again")
                .clicked();
        });
    }
    ui.separator();
    // Sliders take the panel's width, less room for their labels.
    ui.spacing_mut().slider_width = (ui.available_width() - 190.0).max(80.0);
    let file = Settings::from_scene(scene);
    ui.label(egui::RichText::new("Double-click a slider to reset it to the file's value.").weak());
    ui.heading("Sampling");
    let r = ui.add(
        slider(&mut settings.samples, Count::SAMPLES.min..=4096)
            .logarithmic(true)
            .text("Samples per pixel"),
    );
    reset(ui, r, &mut settings.samples, file.samples);
    ui.checkbox(&mut settings.error_estimate, "Error estimate")
        .on_hover_text("Even and odd passes follow independent patterns, whose difference estimates the error (shown, charted, and read by the error goal and adaptive sampling). Off: every pass follows one pattern of the whole target, less noise at edges for the same samples, and no estimate");
    if !settings.error_estimate {
        // Both read the estimate; unticked here, not just clamped off, so they show off.
        settings.adaptive = false;
        settings.error_goal_percent = 0.0;
    }
    let estimating = settings.error_estimate;
    ui.add_enabled_ui(estimating, |ui| ui.horizontal(|ui| {
        let label = ui.label("Stop at est. error (%)");
        let r = ui
            .add(
                egui::DragValue::new(&mut settings.error_goal_percent)
                    .range(Bound::ERROR_GOAL.min..=Bound::ERROR_GOAL.max)
                    .speed(0.05)
                    .max_decimals(2)
                    .update_while_editing(false)
                    .custom_formatter(|v, _| if v == 0.0 { "off".into() } else { format!("{v:.2}") }),
            )
            .labelled_by(label.id)
            .on_hover_text("Render until the estimated relative error is this low (or the target is reached); 0 = off");
        reset(ui, r, &mut settings.error_goal_percent, 0.0);
    }));
    ComboBox::from_label("Noise from")
        .selected_text(settings.noise_from.clone())
        .show_ui(ui, |ui| {
            let all = crate::settings::ALL_EFFECTS;
            ui.selectable_value(&mut settings.noise_from, all.to_string(), "all effects")
                .on_hover_text("Render normally");
            for (_, name) in crate::sampling::Effect::ALL {
                ui.selectable_value(&mut settings.noise_from, name.to_string(), name)
                    .on_hover_text("Freeze every other effect's samples: the noise, the chart and the error estimate are this effect's alone");
            }
        });
    ComboBox::from_label("Sampler")
        .selected_text(settings.sampler.clone())
        .show_ui(ui, |ui| {
            for (_, name) in SamplerKind::ALL {
                ui.selectable_value(&mut settings.sampler, name.to_string(), name);
            }
        });
    ui.add_enabled(estimating, egui::Checkbox::new(&mut settings.adaptive, "Adaptive sampling"))
        .on_hover_text("The first pass takes 8 samples of every pixel; after it each pixel takes what its noise asks: flat ones render in a share of the passes (at least 1 in 4, or 1 in 16 where they have shown no noise), noisy ones up to 64 samples a pass, weighted so the image stays unbiased; the target then counts passes");
    ui.horizontal(|ui| {
        let label = ui.label("Seed");
        ui.add(
            egui::DragValue::new(&mut settings.seed)
                .speed(1.0)
                .update_while_editing(false),
        )
        .labelled_by(label.id);
    });
    let r = ui.add(
        slider(
            &mut settings.max_depth,
            Count::DEPTH.min..=Count::DEPTH.max.min(16),
        )
        .text("Max depth"),
    );
    reset(ui, r, &mut settings.max_depth, file.max_depth);
    ComboBox::from_label("Resolution")
        .selected_text(scale_label(settings.resolution_scale))
        .show_ui(ui, |ui| {
            for s in RESOLUTION_SCALES {
                ui.selectable_value(&mut settings.resolution_scale, s, scale_label(s));
            }
        });
    let r = ui.add(
        slider(&mut settings.exposure_stops, Bound::EXPOSURE.range()).text("Exposure (stops)"),
    );
    reset(ui, r, &mut settings.exposure_stops, 0.0);
    ui.separator();
    ui.heading("Glossy reflection and translucency");
    let r = ui.add(slider(&mut settings.spread_scale, Bound::MULTIPLIER.range()).text("Spread ×"));
    reset(ui, r, &mut settings.spread_scale, 1.0);
    // Every material with a lobe: reflection, or transmission (frosted glass).
    for (i, m) in scene.materials.iter().enumerate() {
        if m.reflect > 0.0 || m.transmit > 0.0 {
            let label = format!("Spread {} (rad)", scene.material_names[i]);
            let r = ui.add(slider(&mut settings.spreads[i], Bound::SPREAD.range()).text(label));
            reset(ui, r, &mut settings.spreads[i], file.spreads[i]);
        }
    }
    ui.separator();
    ui.heading("Lights");
    let r = ui.add(slider(&mut settings.radius_scale, Bound::MULTIPLIER.range()).text("Radius ×"));
    reset(ui, r, &mut settings.radius_scale, 1.0);
    for (i, light) in scene.lights.iter().enumerate() {
        // Up to twice the file's radius, or a tenth of the light's distance to the camera
        // for a point light, so the slider has a useful range either way.
        let reach = (light.center - scene.camera.eye).length();
        let max = (2.0 * light.radius).max(0.1 * reach).max(1e-3);
        let r = ui.add(
            slider(&mut settings.light_radii[i], 0.0..=max)
                .text(format!("Light {} radius", scene.light_names[i])),
        );
        reset(ui, r, &mut settings.light_radii[i], file.light_radii[i]);
    }
    ui.separator();
    ui.heading("Camera");
    let reach = scene.camera.focus_distance.max(1e-3);
    let r =
        ui.add(slider(&mut settings.aperture, 0.0..=0.25 * reach).text("Aperture (lens radius)"));
    reset(ui, r, &mut settings.aperture, file.aperture);
    let r = ui
        .add(
            slider(&mut settings.focus_distance, 1e-3 * reach..=4.0 * reach)
                .logarithmic(true)
                .text("Focus distance"),
        )
        .on_hover_text("Or click the image to focus on the point under the cursor");
    reset(ui, r, &mut settings.focus_distance, file.focus_distance);
    let r = ui.add(slider(&mut settings.shutter_length, 0.0..=2.0).text("Shutter length"));
    reset(ui, r, &mut settings.shutter_length, file.shutter_length);
    actions
}

/// A double-click on a control puts back `default`, the scene file's value. A slider
/// senses drags only, so the clicks are caught over it: egui gives clicks and drags to
/// the widgets that sense them, so the slider still drags.
fn reset<T>(ui: &egui::Ui, response: egui::Response, value: &mut T, default: T) {
    let clicks = ui.interact(
        response.rect,
        response.id.with("reset"),
        egui::Sense::click(),
    );
    if clicks.double_clicked() {
        *value = default;
    }
}

/// A slider that keeps values set elsewhere (the scene file, a click to focus) even when they
/// lie outside its range; only the user's own edits are held to the range, and `Settings`
/// clamps everything to what is valid anyway.
fn slider<'a, N: egui::emath::Numeric>(
    value: &'a mut N,
    range: std::ops::RangeInclusive<N>,
) -> Slider<'a> {
    // A typed value applies on Enter (or leaving the field), not at every keystroke.
    Slider::new(value, range)
        .clamping(SliderClamping::Edits)
        .update_while_editing(false)
}

fn scale_label(s: f32) -> String {
    if s >= 1.0 {
        "full".into()
    } else {
        format!("1/{}", (1.0 / s).round())
    }
}

/// The status line: pass k / N, elapsed time, rays/s, passes/s, time to the target, the
/// samples per pixel when adaptive sampling took other than one a pass, and the count of dropped (NaN or
/// infinite) samples when there are any.
pub fn status_text(frame: &Frame, paused: bool) -> String {
    let s = &frame.stats;
    let state = if paused {
        "paused"
    } else if s.passes >= frame.target {
        "done"
    } else {
        "rendering"
    };
    let remaining = frame.target.saturating_sub(s.passes);
    // A paused render has no time to go: it is not going.
    let eta = if s.passes > 0 && remaining > 0 && !paused {
        format!(
            ", {} to go",
            fmt_duration(s.time.mul_f64(remaining as f64 / s.passes as f64))
        )
    } else {
        String::new()
    };
    // A sample left out of the image is a bias the user must be able to see.
    let dropped = match s.rays.invalid {
        0 => String::new(),
        n => format!(" · {n} NaN/infinite samples dropped"),
    };
    // Adaptive sampling takes other counts than one a pixel a pass; the count is then worth
    // seeing.
    let pixels = frame.width as u64 * frame.height as u64;
    let samples = match s.rays.camera {
        n if n != s.passes as u64 * pixels => format!(
            " · {:.1} samples/pixel (adaptive)",
            n as f64 / pixels as f64
        ),
        _ => String::new(),
    };
    let per_second = |n: u64| n as f64 / s.time.as_secs_f64().max(1e-9) / 1e6;
    let kinds = format!(
        "\nMrays/s: camera {:.2}, shadow {:.2}, reflection {:.2}, transmission {:.2}",
        per_second(s.rays.camera),
        per_second(s.rays.shadow),
        per_second(s.rays.reflection),
        per_second(s.rays.transmission)
    );
    format!(
        "pass {} / {} ({state}) · {} · {:.2} Mrays/s · {:.1} passes/s{eta}{samples}{dropped}{kinds}",
        s.passes,
        frame.target,
        fmt_duration(s.time),
        s.rays_per_second() / 1e6,
        s.passes_per_second(),
    )
}

fn fmt_duration(d: Duration) -> String {
    let secs = d.as_secs_f64();
    if secs < 60.0 {
        format!("{secs:.1} s")
    } else {
        format!("{}:{:02} min", (secs / 60.0) as u64, secs as u64 % 60)
    }
}
