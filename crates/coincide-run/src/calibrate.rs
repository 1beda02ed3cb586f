//! Calibration from the target itself: the edge model measured on a rig by scans whose
//! answers depend only on the target's known dimensions, fitted by least squares.

use serde::{Deserialize, Serialize};

/// One fitted parameter with its standard error.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FitParameter {
    pub name: String,
    pub value: f64,
    /// The standard error from the fit's residuals (same unit as the value).
    pub standard_error: f64,
    pub unit: String,
}

/// What a calibration's fit found.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FitReport {
    pub parameters: Vec<FitParameter>,
    /// Readings that went into the fit.
    pub readings: usize,
    /// The residuals' root mean square (mm).
    pub residual_rms_mm: f64,
}
