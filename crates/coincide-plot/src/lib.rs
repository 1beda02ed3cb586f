//! Figures as data: series of `(x, y)` points with labelled axes, written as CSV, and
//! (with the `png` feature) drawn as PNG plots.
#![warn(unreachable_pub)]

use serde::Serialize;

#[cfg(feature = "png")]
mod png;
#[cfg(feature = "png")]
pub use png::{write_png, PlotError};

/// One curve: points `(x, y)`; a `None` y is a gap where the model has no answer.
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
