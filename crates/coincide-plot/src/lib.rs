//! Figures as data: series of `(x, y)` points with labelled axes, written as CSV, and
//! (with the `png` feature) drawn as PNG plots.
#![warn(unreachable_pub)]

use serde::Serialize;

#[cfg(feature = "png")]
mod png;
#[cfg(feature = "png")]
pub use png::{write_png, PlotError};

/// One curve: points `(x, y)`; a `None` y is a gap where the model has no answer. A point
/// alone between gaps is drawn as a marker, so a scatter is points separated by gaps.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, Option<f64>)>,
}

/// The data of one figure, with labelled axes (units in the labels).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Figure {
    /// File stem, e.g. `fig07-error-vs-b-initial`.
    pub id: &'static str,
    pub title: String,
    pub x_label: &'static str,
    pub y_label: &'static str,
    pub series: Vec<Series>,
    /// Horizontal reference lines `(label, y)`.
    pub reference_lines: Vec<(String, f64)>,
    /// What the figure shows and where the report's own figure differs.
    pub caption: String,
}

impl Figure {
    /// A histogram of `values` in `bins` equal bins between their min and max, as the
    /// staircase outline of the bars (y = runs per bin).
    pub fn histogram(
        id: &'static str,
        title: String,
        x_label: &'static str,
        values: &[f64],
        bins: usize,
    ) -> Self {
        let bins = bins.max(1);
        let min = values.iter().copied().fold(f64::INFINITY, f64::min);
        let max = values.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let width = ((max - min) / bins as f64).max(1e-9);
        let mut counts = vec![0u32; bins];
        for x in values {
            counts[(((x - min) / width) as usize).min(bins - 1)] += 1;
        }
        let edge = |i: usize| min + width * i as f64;
        let mut points = vec![(min, Some(0.0))];
        for (i, c) in counts.iter().enumerate() {
            let c = Some(f64::from(*c));
            points.extend([(edge(i), c), (edge(i + 1), c)]);
        }
        points.push((edge(bins), Some(0.0)));
        Self {
            id,
            title,
            x_label,
            y_label: "runs",
            series: vec![Series {
                name: format!("runs per bin ({width:.3} wide)"),
                points,
            }],
            reference_lines: vec![],
            caption: String::new(),
        }
    }

    /// The figure as CSV: one `x` column and one column per series (empty = gap).
    /// All series share the x grid.
    pub fn to_csv(&self) -> String {
        let mut out = String::new();
        out.push_str(&csv_field(self.x_label));
        for s in &self.series {
            out.push(',');
            out.push_str(&csv_field(&format!("{} [{}]", s.name, self.y_label)));
        }
        out.push('\n');
        let rows = self.series.first().map_or(0, |s| s.points.len());
        for i in 0..rows {
            out.push_str(&format!("{}", self.series[0].points[i].0));
            for s in &self.series {
                out.push(',');
                if let Some(Some(y)) = s.points.get(i).map(|p| p.1) {
                    out.push_str(&format!("{y}"));
                }
            }
            out.push('\n');
        }
        out
    }
}

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn a_histogram_counts_every_value_once() {
        let v = [0.0, 0.1, 0.2, 0.9, 1.0, 1.0];
        let f = super::Figure::histogram("h", String::new(), "x", &v, 4);
        let p = &f.series[0].points;
        // Outline: a start, two points a bar, an end.
        assert_eq!(p.len(), 2 + 2 * 4);
        let bars: Vec<f64> = p[1..p.len() - 1]
            .iter()
            .step_by(2)
            .filter_map(|q| q.1)
            .collect();
        assert_eq!(bars, [3.0, 0.0, 0.0, 3.0]);
        assert_eq!((p[0].0, p[p.len() - 1].0), (0.0, 1.0));
    }

    use super::*;

    #[test]
    fn csv_has_a_header_gaps_and_quoted_labels() {
        let f = Figure {
            id: "t",
            title: "t".into(),
            x_label: "x (mm)",
            y_label: "y, signal (nW)",
            series: vec![Series {
                name: "a".into(),
                points: vec![(0.0, Some(1.5)), (1.0, None)],
            }],
            reference_lines: vec![],
            caption: String::new(),
        };
        assert_eq!(f.to_csv(), "x (mm),\"a [y, signal (nW)]\"\n0,1.5\n1,\n");
    }
}
