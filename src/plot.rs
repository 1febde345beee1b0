//! Drawing `penumbra chart`'s two log-log panels with plotters: RMSE against wall seconds
//! (speed against accuracy) and RMSE against samples per pixel, one coloured line per
//! curve with its fitted slope in the legend, the film's own estimate of each as a dashed
//! line of the same colour, and a grey reference slope of -1/2. The font (Hack, MIT and
//! Bitstream Vera licences, `assets/fonts`) is compiled in, so no system font is needed.

use crate::chart::{log_log_slope, Point};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::sync::OnceLock;

const FONT: &[u8] = include_bytes!("../assets/fonts/Hack-Regular.ttf");
const FAMILY: &str = "sans-serif";

/// Line colours, one per curve in order (the first six of Tableau 10).
const COLOURS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];

/// The two panels for `curves` (name, points) as 8-bit RGB rows of a `width x height`
/// image.
pub fn draw(
    curves: &[(String, Vec<Point>)],
    title: &str,
    (width, height): (u32, u32),
) -> Result<Vec<u8>, String> {
    static REGISTERED: OnceLock<Result<(), String>> = OnceLock::new();
    REGISTERED
        .get_or_init(|| {
            plotters::style::register_font(FAMILY, FontStyle::Normal, FONT)
                .map_err(|_| "the compiled-in chart font does not load".to_string())
        })
        .clone()?;
    let mut rgb = vec![255u8; width as usize * height as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (width, height)).into_drawing_area();
        let fail = |e: &dyn std::fmt::Display| format!("drawing the chart: {e}");
        root.fill(&WHITE).map_err(|e| fail(&e))?;
        let root = root.titled(title, (FAMILY, 22)).map_err(|e| fail(&e))?;
        let (left, right) = root.split_horizontally(width / 2);
        panel(&left, curves, Axis::Seconds).map_err(|e| fail(&e))?;
        panel(&right, curves, Axis::Samples).map_err(|e| fail(&e))?;
        root.present().map_err(|e| fail(&e))?;
    }
    Ok(rgb)
}

/// What a panel's x axis shows.
#[derive(Clone, Copy)]
enum Axis {
    Seconds,
    Samples,
}

impl Axis {
    fn of(self, p: &Point) -> f64 {
        match self {
            Axis::Seconds => p.seconds.max(1e-6),
            Axis::Samples => p.samples as f64,
        }
    }

    fn label(self) -> &'static str {
        match self {
            Axis::Seconds => "wall seconds per render",
            Axis::Samples => "samples per pixel",
        }
    }
}

/// A tick's label when it is 1, 2 or 5 times a power of ten (`0.002`, `50`), else none:
/// log axes get a tick at every digit, and labelling all of them crowds the axis.
fn decade_label(v: f64) -> String {
    let exponent = v.log10().floor();
    let mantissa = (v / 10f64.powf(exponent)).round();
    if ![1.0, 2.0, 5.0].contains(&mantissa) {
        return String::new();
    }
    let decimals = (-exponent).max(0.0) as usize;
    format!("{:.*}", decimals, mantissa * 10f64.powf(exponent))
}

/// The smallest and largest of `values`, widened by a quarter on a log scale.
fn log_range(values: impl Iterator<Item = f64>) -> std::ops::Range<f64> {
    let (lo, hi) = values
        .filter(|v| *v > 0.0 && v.is_finite())
        .fold((f64::MAX, f64::MIN_POSITIVE), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    let (lo, hi) = if lo > hi { (1.0, 10.0) } else { (lo, hi) };
    lo / 1.25..(hi * 1.25).max(lo * 2.0)
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;
type Failure<'a> = DrawingAreaErrorKind<<BitMapBackend<'a> as DrawingBackend>::ErrorType>;

fn panel<'a>(
    area: &Area<'a>,
    curves: &[(String, Vec<Point>)],
    axis: Axis,
) -> Result<(), Failure<'a>> {
    let all = || curves.iter().flat_map(|(_, pts)| pts.iter());
    let xs = log_range(all().map(|p| axis.of(p)));
    let ys = log_range(
        all()
            .flat_map(|p| [Some(p.rmse), p.estimated_rmse])
            .flatten(),
    );
    let mut chart = ChartBuilder::on(area)
        .margin(14)
        .x_label_area_size(44)
        .y_label_area_size(72)
        .build_cartesian_2d(xs.clone().log_scale(), ys.log_scale())?;
    chart
        .configure_mesh()
        .x_desc(axis.label())
        .y_desc("RMSE of luminance")
        .label_style((FAMILY, 14))
        .axis_desc_style((FAMILY, 15))
        .light_line_style(RGBColor(235, 235, 235))
        .y_label_formatter(&|v| decade_label(*v))
        .x_label_formatter(&|v| decade_label(*v))
        .draw()?;
    for (i, (name, pts)) in curves.iter().enumerate() {
        let colour = COLOURS[i % COLOURS.len()];
        let line: Vec<(f64, f64)> = pts.iter().map(|p| (axis.of(p), p.rmse)).collect();
        let slope = log_log_slope(&line).map_or("-".into(), |s| format!("{s:.2}"));
        chart
            .draw_series(LineSeries::new(line.clone(), colour.stroke_width(2)))?
            .label(format!("{name}: slope {slope}"))
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 24, y)], colour.stroke_width(2)));
        chart.draw_series(line.iter().map(|&p| Circle::new(p, 3, colour.filled())))?;
        let estimate: Vec<(f64, f64)> = pts
            .iter()
            .filter_map(|p| Some((axis.of(p), p.estimated_rmse?)))
            .collect();
        chart.draw_series(DashedLineSeries::new(
            estimate,
            6,
            4,
            colour.stroke_width(1),
        ))?;
    }
    // A slope of -1/2 through the middle of the first curve: where independent samples go.
    if let Some(p) = curves.first().and_then(|(_, pts)| pts.get(pts.len() / 2)) {
        let (x0, y0) = (axis.of(p), p.rmse);
        let through = |x: f64| (x, y0 * (x / x0).powf(-0.5));
        let grey = RGBColor(120, 120, 120);
        chart
            .draw_series(LineSeries::new(
                [through(xs.start), through(xs.end)],
                grey.stroke_width(1),
            ))?
            .label("slope -1/2; dashed: the film's estimate")
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 24, y)], grey.stroke_width(1)));
    }
    chart
        .configure_series_labels()
        .label_font((FAMILY, 14))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .draw()
}
