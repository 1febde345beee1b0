//! The live chart: the estimated relative error against elapsed render time, log-log, for
//! the render in progress and the last few settings before it, so the user sees what a
//! change did to the trade-off between speed and accuracy.
//!
//! Points come from the session's per-pass history ([`crate::render::History`]): the
//! error estimate after each pass over the image's RMS luminance now (the mean converges
//! long before the error does), against the render time up to that pass.

use crate::driver::Frame;
use crate::settings::Settings;
use egui_plot::{HoverPosition, Legend, Line, LineStyle, Plot, PlotPoints};
use std::collections::VecDeque;

/// How many earlier settings keep their curves beside the current one.
const KEPT: usize = 4;

/// One render's curve: `[log10 seconds, log10 relative error]` points.
#[derive(Clone, Debug, PartialEq)]
struct Curve {
    generation: u64,
    settings: Settings,
    points: Vec<[f64; 2]>,
}

/// The curves the chart draws.
#[derive(Clone, Debug, Default)]
pub struct ErrorChart {
    current: Option<Curve>,
    kept: VecDeque<(String, Curve)>,
}

impl ErrorChart {
    /// Takes the newest frame of the render made with `settings`; a frame of a new render
    /// moves the previous curve among the kept ones, labelled by what it had otherwise.
    pub fn update(&mut self, frame: &Frame, settings: &Settings) {
        if frame.preview {
            return;
        }
        let is_new = self
            .current
            .as_ref()
            .is_none_or(|c| c.generation != frame.generation);
        if is_new {
            if let Some(old) = self.current.take().filter(|c| c.points.len() >= 2) {
                let label = label_of(&old.settings, settings);
                self.kept.push_front((label, old));
                self.kept.truncate(KEPT);
            }
        }
        // Relative to the image's RMS luminance now: relative error over absolute.
        let scale = match (frame.relative_error, frame.estimated_rmse) {
            (Some(r), Some(e)) if e > 0.0 => r / e,
            _ => return,
        };
        let points = frame
            .history
            .records()
            .iter()
            .filter_map(|p| {
                let e = p.estimated_rmse? * scale;
                let t = p.elapsed.as_secs_f64();
                (e > 0.0 && t > 0.0).then(|| [t.log10(), e.log10()])
            })
            .collect();
        self.current = Some(Curve {
            generation: frame.generation,
            settings: settings.clone(),
            points,
        });
    }

    /// The labels of the kept curves, newest first.
    pub fn kept_labels(&self) -> Vec<&str> {
        self.kept.iter().map(|(l, _)| l.as_str()).collect()
    }

    /// Points on the current curve.
    pub fn current_points(&self) -> usize {
        self.current.as_ref().map_or(0, |c| c.points.len())
    }

    /// Draws the chart, the current curve named `name`; `beside` adds another chart's
    /// current curve (the other side of an A/B comparison) under its own name.
    pub fn show(&self, ui: &mut egui::Ui, name: &str, beside: Option<(&str, &ErrorChart)>) {
        let power = |v: f64| format!("{:.3}", 10f64.powf(v));
        let percent = |v: f64| format!("{:.2}%", 100.0 * 10f64.powf(v));
        Plot::new("error against time")
            .height(180.0)
            .legend(Legend::default())
            .x_axis_label("seconds (log)")
            .y_axis_label("est. relative error (log)")
            .x_axis_formatter(move |m, _| power(m.value))
            .y_axis_formatter(move |m, _| percent(m.value))
            .label_formatter(move |hover| match hover {
                HoverPosition::NearDataPoint {
                    plot_name,
                    position,
                    ..
                } => Some(format!(
                    "{plot_name}: {} s, {}",
                    power(position.x),
                    percent(position.y)
                )),
                HoverPosition::Elsewhere { .. } => None,
            })
            .allow_scroll(false)
            .show(ui, |plot| {
                for (label, c) in self.kept.iter().rev() {
                    let line = Line::new(label.clone(), PlotPoints::from(c.points.clone()));
                    plot.line(line.style(LineStyle::dashed_loose()));
                }
                let currents = [Some((name, self)), beside].into_iter().flatten();
                for (name, chart) in currents {
                    if let Some(c) = &chart.current {
                        let line = Line::new(name, PlotPoints::from(c.points.clone()));
                        plot.line(line.width(2.0));
                    }
                }
            });
    }
}

/// What `old` set otherwise than `now`: "light_radii [0.8]; sampler jittered".
fn label_of(old: &Settings, now: &Settings) -> String {
    let differences = old.differences(now);
    if differences.is_empty() {
        "same settings".into()
    } else {
        differences.join("; ")
    }
}
