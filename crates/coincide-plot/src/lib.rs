//! Figures as data: series of `(x, y)` points with labelled axes, written as CSV, and
//! (with the `png` feature) drawn as PNG plots.
#![warn(unreachable_pub)]

use serde::Serialize;

#[cfg(feature = "png")]
mod png;
#[cfg(feature = "png")]
pub use png::{write_histogram_png, write_png, PlotError};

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

/// A histogram: whole counts of values in equal bins, with the mean and the standard
/// deviation (n − 1) of the values counted. Drawn as bars on a whole-number count axis,
/// with zero and the mean ± σ marked ([`write_histogram_png`]); the `coincide view`
/// pages draw the same data.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Histogram {
    /// File stem, e.g. `repeatability-x`.
    pub id: &'static str,
    pub title: String,
    /// The values' axis, unit included.
    pub x_label: &'static str,
    /// The bins' edges, one more than the bins, increasing.
    pub edges: Vec<f64>,
    /// Values per bin (the last bin includes its upper edge).
    pub counts: Vec<u64>,
    /// Values counted (the finite ones given).
    pub n: usize,
    pub mean: f64,
    /// Standard deviation (n − 1; 0 for one value).
    pub std: f64,
}

impl Histogram {
    /// The histogram of the finite `values` in `bins` equal bins between their min and
    /// max (a bin 1 wide around them where they are all equal); `None` without a
    /// finite value.
    pub fn of(
        id: &'static str,
        title: String,
        x_label: &'static str,
        values: &[f64],
        bins: usize,
    ) -> Option<Self> {
        let v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
        if v.is_empty() {
            return None;
        }
        let bins = bins.max(1);
        let mut min = v.iter().copied().fold(f64::INFINITY, f64::min);
        let mut max = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        if max - min <= 1e-12 * min.abs().max(1.0) {
            (min, max) = (min - 0.5, max + 0.5);
        }
        let width = (max - min) / bins as f64;
        let mut counts = vec![0u64; bins];
        for x in &v {
            counts[(((x - min) / width) as usize).min(bins - 1)] += 1;
        }
        let mut edges: Vec<f64> = (0..bins).map(|i| min + width * i as f64).collect();
        edges.push(max);
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        let std = if v.len() > 1 {
            (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
        } else {
            0.0
        };
        Some(Self {
            id,
            title,
            x_label,
            edges,
            counts,
            n: v.len(),
            mean,
            std,
        })
    }

    /// The histogram of whole numbers (half-steps, say): one bin per integer, centred on
    /// it, where they span at most `max_bins`; otherwise as [`Histogram::of`].
    pub fn of_integers(
        id: &'static str,
        title: String,
        x_label: &'static str,
        values: &[i64],
        max_bins: usize,
    ) -> Option<Self> {
        let (lo, hi) = (values.iter().min()?, values.iter().max()?);
        let v: Vec<f64> = values.iter().map(|x| *x as f64).collect();
        let span = usize::try_from(hi.abs_diff(*lo)).unwrap_or(usize::MAX);
        let mut h = Self::of(
            id,
            title,
            x_label,
            &v,
            span.saturating_add(1).min(max_bins.max(1)),
        )?;
        if span < max_bins {
            h.edges = (0..=span + 1)
                .map(|k| *lo as f64 - 0.5 + k as f64)
                .collect();
            h.counts = vec![0; span + 1];
            for x in values {
                h.counts[usize::try_from(x.abs_diff(*lo)).unwrap_or(0)] += 1;
            }
        }
        Some(h)
    }

    /// The largest count of a bin.
    pub fn max_count(&self) -> u64 {
        self.counts.iter().copied().max().unwrap_or(0)
    }

    /// The histogram as CSV: one row per bin (`bin_from`, `bin_to`, `runs`).
    pub fn to_csv(&self) -> String {
        let mut out = format!(
            "{},{},runs\n",
            csv_field(&format!("bin from: {}", self.x_label)),
            csv_field(&format!("bin to: {}", self.x_label))
        );
        for (i, c) in self.counts.iter().enumerate() {
            out.push_str(&format!("{},{},{c}\n", self.edges[i], self.edges[i + 1]));
        }
        out
    }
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
    fn a_histogram_has_whole_counts_mean_and_sigma() {
        let h = Histogram::of(
            "h",
            String::new(),
            "x",
            &[0.0, 0.1, 0.2, 0.9, 1.0, 1.0, f64::NAN],
            4,
        )
        .unwrap();
        assert_eq!(h.counts, [3, 0, 0, 3]);
        assert_eq!(h.edges.len(), 5);
        assert_eq!((h.edges[0], h.edges[4]), (0.0, 1.0));
        assert_eq!(h.n, 6);
        assert!((h.mean - 3.2 / 6.0).abs() < 1e-12);
        assert!(h.std > 0.0);
        assert_eq!(h.max_count(), 3);
        assert!(h.to_csv().ends_with("0.75,1,3\n"), "{}", h.to_csv());
        // All equal: one bin a unit wide around them.
        let h = Histogram::of("h", String::new(), "x", &[2.0, 2.0], 3).unwrap();
        assert_eq!(
            (h.edges[0], h.edges[3], h.counts.iter().sum::<u64>()),
            (1.5, 2.5, 2)
        );
        assert!(Histogram::of("h", String::new(), "x", &[f64::NAN], 3).is_none());
        // Whole numbers: a bin per integer, centred on it.
        let h = Histogram::of_integers("h", String::new(), "x", &[-1, 2, 2, 0], 20).unwrap();
        assert_eq!(h.edges, [-1.5, -0.5, 0.5, 1.5, 2.5]);
        assert_eq!(h.counts, [1, 1, 0, 2]);
        assert_eq!(h.n, 4);
        assert!((h.mean - 0.75).abs() < 1e-12);
    }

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
