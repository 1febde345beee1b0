//! The image view: the rendered texture fitted to the panel or at a chosen zoom, panned
//! by dragging, zoomed with the wheel around the cursor. Purely a display transform: it
//! never touches the render.

use egui::{Color32, Pos2, Rect, Sense, TextureHandle, Vec2};

/// Zoom limits, in screen pixels per image pixel.
const ZOOM_RANGE: (f32, f32) = (0.05, 32.0);

/// How the image is placed in its panel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImageView {
    /// Fit the whole image into the panel (zoom follows the panel's size).
    pub fit: bool,
    /// Screen pixels per image pixel when not fitting.
    pub zoom: f32,
    /// Offset of the image centre from the panel centre, screen pixels.
    pub pan: Vec2,
    /// The zoom last drawn (the fitted one in fit mode).
    shown: f32,
}

/// What the pointer did over the image, in `[0, 1]^2` image coordinates (origin top-left).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Pointer {
    /// Where a click landed on the image.
    pub clicked: Option<Pos2>,
    /// Where the pointer rests on the image.
    pub hovered: Option<Pos2>,
}

impl Default for ImageView {
    fn default() -> Self {
        Self {
            fit: true,
            zoom: 1.0,
            pan: Vec2::ZERO,
            shown: 1.0,
        }
    }
}

impl ImageView {
    /// Shows 1:1 pixels, centred.
    pub fn actual_size(&mut self) {
        *self = Self {
            fit: false,
            zoom: 1.0,
            pan: Vec2::ZERO,
            shown: 1.0,
        };
    }

    /// Screen pixels per image pixel as last drawn.
    pub fn shown_zoom(&self) -> f32 {
        self.shown
    }

    /// Draws `texture` (of `size` image pixels) into the rest of `ui`, and says where the
    /// pointer is on it.
    pub fn show(&mut self, ui: &mut egui::Ui, texture: &TextureHandle, size: Vec2) -> Pointer {
        let (panel, response) =
            ui.allocate_exact_size(ui.available_size(), Sense::click_and_drag());
        let fit_zoom = (panel.width() / size.x)
            .min(panel.height() / size.y)
            .max(f32::MIN_POSITIVE);
        if response.dragged() {
            self.take_over(fit_zoom);
            self.pan += response.drag_delta();
        }
        if response.hovered() {
            let scroll = ui.input(|i| i.smooth_scroll_delta.y);
            if scroll != 0.0 {
                self.take_over(fit_zoom);
                let old = self.zoom;
                self.zoom = (old * (scroll / 200.0).exp()).clamp(ZOOM_RANGE.0, ZOOM_RANGE.1);
                // Keep the image point under the cursor where it is.
                if let Some(cursor) = response.hover_pos() {
                    let from_centre = cursor - panel.center() - self.pan;
                    self.pan -= from_centre * (self.zoom / old - 1.0);
                }
            }
        }
        let zoom = if self.fit { fit_zoom } else { self.zoom };
        self.shown = zoom;
        let rect = Rect::from_center_size(
            panel.center() + if self.fit { Vec2::ZERO } else { self.pan },
            size * zoom,
        );
        ui.painter().with_clip_rect(panel).image(
            texture.id(),
            rect,
            Rect::from_min_max(Pos2::ZERO, Pos2::new(1.0, 1.0)),
            Color32::WHITE,
        );
        let on_image = |p: Option<Pos2>| {
            p.filter(|p| rect.contains(*p))
                .map(|p| ((p - rect.min) / rect.size()).to_pos2())
        };
        Pointer {
            clicked: on_image(
                response
                    .clicked()
                    .then(|| response.interact_pointer_pos())
                    .flatten(),
            ),
            hovered: on_image(response.hover_pos()),
        }
    }

    /// Leaves fit mode at the zoom it showed, so a drag or wheel starts from what is seen.
    fn take_over(&mut self, fit_zoom: f32) {
        if self.fit {
            self.fit = false;
            self.zoom = fit_zoom;
            self.pan = Vec2::ZERO;
        }
    }
}
