//! The image view: the rendered texture fitted to the panel or at a chosen zoom, panned
//! by dragging, zoomed with the wheel around the cursor; in an A/B comparison, two textures
//! split by a draggable divider. Purely a display transform: it never touches the render.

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
    /// pointer is on it. With a `split`, the part right of its divider (a fraction of the
    /// image's width, which dragging the divider moves) shows the split's texture instead.
    pub fn show(
        &mut self,
        ui: &mut egui::Ui,
        texture: &TextureHandle,
        size: Vec2,
        split: Option<(&TextureHandle, &mut f32)>,
    ) -> Pointer {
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
        let painter = ui.painter().with_clip_rect(panel);
        let at = split.as_ref().map_or(1.0, |(_, at)| **at);
        // Image from `u0` to `u1` of its width, drawn where it lies in `rect`.
        let draw = |texture: &TextureHandle, u0: f32, u1: f32| {
            let x = |u: f32| rect.min.x + u * rect.width();
            let part = Rect::from_x_y_ranges(x(u0)..=x(u1), rect.y_range());
            let uv = Rect::from_min_max(Pos2::new(u0, 0.0), Pos2::new(u1, 1.0));
            painter.image(texture.id(), part, uv, Color32::WHITE);
        };
        draw(texture, 0.0, at);
        if let Some((right, at)) = split {
            draw(right, *at, 1.0);
            *at = divider(ui, &painter, rect, *at);
        }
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

/// Draws the A/B divider at fraction `at` of `image`'s width, with labels either side, and
/// returns where dragging it moved it (kept within the image).
fn divider(ui: &mut egui::Ui, painter: &egui::Painter, image: Rect, at: f32) -> f32 {
    let x = image.min.x + at * image.width();
    let handle = Rect::from_x_y_ranges(x - 4.0..=x + 4.0, image.y_range());
    let response = ui
        .interact(handle, ui.scope_id().with("ab divider"), Sense::drag())
        .on_hover_cursor(egui::CursorIcon::ResizeHorizontal);
    response.widget_info(|| egui::WidgetInfo::labeled(egui::Role::Splitter, true, "A/B divider"));
    let stroke = egui::Stroke::new(2.0, Color32::WHITE);
    painter.vline(x, image.y_range(), stroke);
    let font = egui::FontId::proportional(14.0);
    let top = image.min.y + 6.0;
    for (text, pos, align) in [
        ("A", Pos2::new(x - 8.0, top), egui::Align2::RIGHT_TOP),
        ("B", Pos2::new(x + 8.0, top), egui::Align2::LEFT_TOP),
    ] {
        painter.text(pos, align, text, font.clone(), Color32::WHITE);
    }
    let moved = at + response.drag_delta().x / image.width().max(1.0);
    moved.clamp(0.0, 1.0)
}
