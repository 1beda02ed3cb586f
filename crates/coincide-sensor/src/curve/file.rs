//! A measured distance curve, as read from its file.

use serde::{Deserialize, Serialize};

/// The unit of a curve's current column.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CurveUnit {
    /// Relative to the curve's own scale (a datasheet's "relative collector current").
    Relative,
    /// Milliamperes of collector current.
    Milliamps,
}

/// One measured point of a curve.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CurvePoint {
    /// Line of the file it came from (1-based).
    pub line: usize,
    /// Distance from the package's front face to the card (mm).
    pub distance_mm: f64,
    /// The current, in the curve's unit.
    pub current: f64,
}

/// A measured distance curve.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DistanceCurve {
    /// The current column's name in the header.
    pub column: String,
    pub unit: CurveUnit,
    pub points: Vec<CurvePoint>,
}

/// Why a curve file was refused; `line` is 1-based.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CurveError {
    #[error("line {line}: {what}")]
    Line { line: usize, what: String },
    #[error("{0}")]
    File(String),
}

fn line_err(line: usize, what: impl Into<String>) -> CurveError {
    CurveError::Line {
        line,
        what: what.into(),
    }
}

/// Current columns a curve may have, and their units.
const CURRENT_COLUMNS: [(&str, CurveUnit); 4] = [
    ("rel_ic", CurveUnit::Relative),
    ("relative", CurveUnit::Relative),
    ("ic_ma", CurveUnit::Milliamps),
    ("ic_milliamps", CurveUnit::Milliamps),
];

impl DistanceCurve {
    /// Reads CSV text: lines starting with `#` are comments; the first other line is the
    /// header, with a distance column `d_mm` and one current column (`rel_ic`: relative,
    /// or `ic_mA`: milliamperes); other columns are ignored. Distances must increase,
    /// currents be finite and ≥ 0.
    pub fn parse(text: &str) -> Result<Self, CurveError> {
        let mut lines = text
            .lines()
            .enumerate()
            .map(|(i, l)| (i + 1, l.trim()))
            .filter(|(_, l)| !l.is_empty() && !l.starts_with('#'));
        let Some((hline, header)) = lines.next() else {
            return Err(CurveError::File(
                "the curve is empty: it needs a header (d_mm,rel_ic or d_mm,ic_mA) and points"
                    .into(),
            ));
        };
        let names: Vec<String> = header.split(',').map(|s| s.trim().to_lowercase()).collect();
        if names.iter().all(|n| n.parse::<f64>().is_ok()) {
            return Err(line_err(
                hline,
                format!("the header is missing: found numbers ({header}) where column names were expected, e.g. d_mm,rel_ic (relative) or d_mm,ic_mA (mA)"),
            ));
        }
        let Some(dcol) = names.iter().position(|n| n == "d_mm") else {
            return Err(line_err(
                hline,
                format!("header {header}: no distance column d_mm (distance from the front face to the card, mm)"),
            ));
        };
        let Some((ccol, unit)) = names.iter().enumerate().find_map(|(i, n)| {
            CURRENT_COLUMNS
                .iter()
                .find(|(c, _)| c == n)
                .map(|(_, u)| (i, *u))
        }) else {
            return Err(line_err(
                hline,
                format!("header {header}: no current column: name it rel_ic (relative) or ic_mA (milliamperes)"),
            ));
        };
        let column = header
            .split(',')
            .nth(ccol)
            .map_or(String::new(), |s| s.trim().to_string());
        let mut points: Vec<CurvePoint> = Vec::new();
        for (line, l) in lines {
            let cells: Vec<&str> = l.split(',').map(str::trim).collect();
            let cell = |i: usize, what: &str| -> Result<f64, CurveError> {
                let text = cells.get(i).copied().unwrap_or("");
                text.parse::<f64>()
                    .map_err(|_| line_err(line, format!("{what} {text:?} is not a number")))
            };
            let d = cell(dcol, "d_mm")?;
            let c = cell(ccol, &column)?;
            if !d.is_finite() || d < 0.0 {
                return Err(line_err(
                    line,
                    format!("d_mm {d} must be a finite distance ≥ 0 mm"),
                ));
            }
            if !c.is_finite() || c < 0.0 {
                return Err(line_err(
                    line,
                    format!("{column} {c} must be a finite current ≥ 0"),
                ));
            }
            if let Some(prev) = points.last() {
                if d <= prev.distance_mm {
                    return Err(line_err(
                        line,
                        format!(
                            "d_mm {d} does not increase (line {} has {})",
                            prev.line, prev.distance_mm
                        ),
                    ));
                }
            }
            points.push(CurvePoint {
                line,
                distance_mm: d,
                current: c,
            });
        }
        if points.is_empty() {
            return Err(line_err(hline, "the curve has a header but no points"));
        }
        Ok(Self {
            column,
            unit,
            points,
        })
    }

    /// The highest point's distance and current.
    pub fn peak(&self) -> (f64, f64) {
        self.points.iter().fold((0.0, f64::NEG_INFINITY), |b, p| {
            if p.current > b.1 {
                (p.distance_mm, p.current)
            } else {
                b
            }
        })
    }
}
