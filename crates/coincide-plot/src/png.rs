//! PNG rendering with plotters and an embedded DejaVu Sans.

use std::path::Path;
use std::sync::Once;

use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};

use crate::{Figure, Histogram};

/// A plot that could not be drawn or written.
#[derive(Debug, thiserror::Error)]
#[error("cannot draw {path}: {message}")]
pub struct PlotError {
    pub path: String,
    pub message: String,
}

static FONT: Once = Once::new();

fn register_fonts() {
    FONT.call_once(|| {
        // The font is compiled in; registration fails only on a corrupt font.
        let _ = register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular());
        let _ = register_font("sans-serif", FontStyle::Bold, dejavu::sans::bold());
    });
}

const COLOURS: [RGBColor; 6] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
];

/// Draws `figure` as a 1000 × 650 PNG at `path`.
pub fn write_png(figure: &Figure, path: &Path) -> Result<(), PlotError> {
    register_fonts();
    let err = |e: &dyn std::fmt::Display| PlotError {
        path: path.display().to_string(),
        message: e.to_string(),
    };
    let points = || figure.series.iter().flat_map(|s| s.points.iter());
    let xs = points().map(|p| p.0);
    let ys = points()
        .filter_map(|p| p.1)
        .chain(figure.reference_lines.iter().map(|r| r.1));
    let (x0, x1) = range(xs).ok_or_else(|| err(&"no points to plot"))?;
    let (y0, y1) = range(ys).ok_or_else(|| err(&"no finite values to plot"))?;
    let pad = 0.05 * (y1 - y0);

    let root = BitMapBackend::new(path, (1000, 650)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(&figure.title, ("sans-serif", 22))
        .margin(16)
        .x_label_area_size(48)
        .y_label_area_size(90)
        .build_cartesian_2d(x0..x1, (y0 - pad)..(y1 + pad))
        .map_err(|e| err(&e))?;
    chart
        .configure_mesh()
        .x_desc(figure.x_label)
        .y_desc(figure.y_label)
        .label_style(("sans-serif", 15))
        .axis_desc_style(("sans-serif", 17))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(|e| err(&e))?;

    for (label, y) in &figure.reference_lines {
        let style = ShapeStyle::from(&RGBColor(120, 120, 120)).stroke_width(1);
        let y = *y;
        chart
            .draw_series(DashedLineSeries::new([(x0, y), (x1, y)], 6, 4, style))
            .map_err(|e| err(&e))?
            .label(label.clone())
            .legend(move |(x, y)| {
                PathElement::new(
                    [(x, y), (x + 20, y)],
                    RGBColor(120, 120, 120).stroke_width(1),
                )
            });
    }
    for (i, series) in figure.series.iter().enumerate() {
        let colour = COLOURS[i % COLOURS.len()];
        // Split at gaps so that no line is drawn across a missing value.
        let mut first = true;
        for run in series.points.split(|p| p.1.is_none_or(|y| !y.is_finite())) {
            if run.is_empty() {
                continue;
            }
            let points: Vec<(f64, f64)> =
                run.iter().filter_map(|p| p.1.map(|y| (p.0, y))).collect();
            // A point alone between gaps is a marker (a scatter series is points and gaps).
            let drawn = if let [p] = points[..] {
                chart
                    .draw_series(std::iter::once(Circle::new(p, 4, colour.filled())))
                    .map_err(|e| err(&e))?
            } else {
                chart
                    .draw_series(LineSeries::new(points, colour.stroke_width(2)))
                    .map_err(|e| err(&e))?
            };
            if first {
                drawn.label(series.name.clone()).legend(move |(x, y)| {
                    PathElement::new([(x, y), (x + 20, y)], colour.stroke_width(2))
                });
                first = false;
            }
        }
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(|e| err(&e))?;
    root.present().map_err(|e| err(&e))?;
    Ok(())
}

/// Draws `histogram` as a 1000 × 650 PNG at `path`: one bar per bin on a whole-number
/// count axis, zero marked by a black line and the mean and mean ± σ by red ones.
pub fn write_histogram_png(histogram: &Histogram, path: &Path) -> Result<(), PlotError> {
    register_fonts();
    let err = |e: &dyn std::fmt::Display| PlotError {
        path: path.display().to_string(),
        message: e.to_string(),
    };
    let h = histogram;
    let (lo, hi) = match (h.edges.first(), h.edges.last()) {
        (Some(lo), Some(hi)) if lo.is_finite() && hi.is_finite() && hi > lo => (*lo, *hi),
        _ => return Err(err(&"the histogram has no bins")),
    };
    // Zero and the mean ± σ are always in view.
    let marks = [0.0, h.mean - h.std, h.mean + h.std];
    let x0 = marks.iter().copied().fold(lo, f64::min);
    let x1 = marks.iter().copied().fold(hi, f64::max);
    let pad = 0.03 * (x1 - x0);
    // Headroom above the tallest bar for the legend.
    let top = h.max_count() + 1 + h.max_count() / 3;

    let root = BitMapBackend::new(path, (1000, 650)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(&h.title, ("sans-serif", 22))
        .margin(16)
        .x_label_area_size(48)
        .y_label_area_size(70)
        .build_cartesian_2d((x0 - pad)..(x1 + pad), 0u64..top)
        .map_err(|e| err(&e))?;
    chart
        .configure_mesh()
        .x_desc(h.x_label)
        .y_desc("runs")
        .y_labels((top as usize + 1).min(12))
        .y_label_formatter(&|v| format!("{v}"))
        .label_style(("sans-serif", 15))
        .axis_desc_style(("sans-serif", 17))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(|e| err(&e))?;
    let bar = COLOURS[0];
    chart
        .draw_series(h.counts.iter().enumerate().map(|(i, c)| {
            Rectangle::new(
                [(h.edges[i], 0), (h.edges[i + 1], *c)],
                bar.mix(0.7).filled(),
            )
        }))
        .map_err(|e| err(&e))?
        .label(format!(
            "runs per bin ({} wide), {} runs",
            plain(h.edges[1] - h.edges[0]),
            h.n
        ))
        .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 20, y + 6)], bar.mix(0.7).filled()));
    chart
        .draw_series(h.counts.iter().enumerate().map(|(i, c)| {
            Rectangle::new(
                [(h.edges[i], 0), (h.edges[i + 1], *c)],
                WHITE.stroke_width(1),
            )
        }))
        .map_err(|e| err(&e))?;
    let vline = |x: f64| [(x, 0u64), (x, top)];
    chart
        .draw_series(LineSeries::new(vline(0.0), BLACK.stroke_width(2)))
        .map_err(|e| err(&e))?
        .label("zero")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLACK.stroke_width(2)));
    let red = COLOURS[1];
    chart
        .draw_series(LineSeries::new(vline(h.mean), red.stroke_width(2)))
        .map_err(|e| err(&e))?
        .label(format!("mean {}", plain(h.mean)))
        .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], red.stroke_width(2)));
    let dashed = ShapeStyle::from(&red).stroke_width(1);
    for (k, x) in [h.mean - h.std, h.mean + h.std].into_iter().enumerate() {
        let drawn = chart
            .draw_series(DashedLineSeries::new(vline(x), 6, 4, dashed))
            .map_err(|e| err(&e))?;
        if k == 0 {
            drawn
                .label(format!("mean ± σ (σ = {})", plain(h.std)))
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], dashed));
        }
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(|e| err(&e))?;
    root.present().map_err(|e| err(&e))?;
    Ok(())
}

/// A number for a legend: four significant digits, no exponent for ordinary sizes.
fn plain(v: f64) -> String {
    let a = v.abs();
    if a != 0.0 && !(1e-3..1e6).contains(&a) {
        format!("{v:.3e}")
    } else {
        let digits = if a >= 1.0 {
            3usize.saturating_sub(a.log10().floor() as usize)
        } else {
            4
        };
        format!("{v:.digits$}")
    }
}

/// The finite range of `values`, widened where it is a single value.
fn range(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        });
    if !lo.is_finite() {
        return None;
    }
    if hi - lo < 1e-12 * lo.abs().max(1.0) {
        let w = 0.5 * lo.abs().max(1.0);
        return Some((lo - w, hi + w));
    }
    Some((lo, hi))
}
