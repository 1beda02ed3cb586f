//! The fit of the optical model to a measured curve.

use coincide_fit::{FitOptions, FitReport, Parameter};
use serde::{Deserialize, Serialize};

use super::{uniform_card_flux_w, CurveQuadrature, CurveUnit, DistanceCurve};
use crate::SensorConfig;

/// A parameter of the optical model a fit can free.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ModelParameter {
    /// `emitter.exponent` m (cos^m θ).
    EmitterExponent,
    /// `emitter.cutoff_deg`.
    EmitterCutoff,
    /// `receiver.exponent` k.
    ReceiverExponent,
    /// `receiver.acceptance_deg`.
    ReceiverAcceptance,
    /// `geometry.separation_mm`.
    Separation,
    /// `geometry.crossing_distance_mm`.
    Crossing,
    /// `geometry.recess_mm`.
    Recess,
    /// The scale from flux to the curve's unit.
    Gain,
}

impl ModelParameter {
    pub const ALL: [ModelParameter; 8] = [
        Self::EmitterExponent,
        Self::EmitterCutoff,
        Self::ReceiverExponent,
        Self::ReceiverAcceptance,
        Self::Separation,
        Self::Crossing,
        Self::Recess,
        Self::Gain,
    ];

    /// The short name `--free` takes.
    pub fn name(self) -> &'static str {
        match self {
            Self::EmitterExponent => "emitter-exponent",
            Self::EmitterCutoff => "emitter-cutoff",
            Self::ReceiverExponent => "receiver-exponent",
            Self::ReceiverAcceptance => "receiver-acceptance",
            Self::Separation => "separation",
            Self::Crossing => "crossing",
            Self::Recess => "recess",
            Self::Gain => "gain",
        }
    }

    /// The settings key it sets, and its unit.
    pub fn key(self) -> (&'static str, &'static str) {
        match self {
            Self::EmitterExponent => ("emitter.exponent", ""),
            Self::EmitterCutoff => ("emitter.cutoff_deg", "deg"),
            Self::ReceiverExponent => ("receiver.exponent", ""),
            Self::ReceiverAcceptance => ("receiver.acceptance_deg", "deg"),
            Self::Separation => ("geometry.separation_mm", "mm"),
            Self::Crossing => ("geometry.crossing_distance_mm", "mm"),
            Self::Recess => ("geometry.recess_mm", "mm"),
            Self::Gain => ("gain", "curve unit per µW"),
        }
    }

    pub fn parse(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|p| p.name() == name)
    }

    /// Bounds the fit keeps to (what a small package can be).
    fn bounds(self) -> (f64, f64) {
        match self {
            Self::EmitterExponent | Self::ReceiverExponent => (0.5, 40.0),
            Self::EmitterCutoff | Self::ReceiverAcceptance => (3.0, 89.0),
            Self::Separation => (0.1, 12.0),
            Self::Crossing => (0.5, 200.0),
            Self::Recess => (0.0, 6.0),
            Self::Gain => (0.0, f64::MAX),
        }
    }

    fn get(self, c: &SensorConfig) -> f64 {
        match self {
            Self::EmitterExponent => c.emitter.exponent,
            Self::EmitterCutoff => c.emitter.cutoff_deg,
            Self::ReceiverExponent => c.receiver.exponent,
            Self::ReceiverAcceptance => c.receiver.acceptance_deg,
            Self::Separation => c.geometry.separation_mm,
            Self::Crossing => c.geometry.crossing_distance_mm,
            Self::Recess => c.geometry.recess_mm,
            Self::Gain => 1.0,
        }
    }

    fn set(self, c: &mut SensorConfig, v: f64) {
        match self {
            Self::EmitterExponent => c.emitter.exponent = v,
            Self::EmitterCutoff => c.emitter.cutoff_deg = v,
            Self::ReceiverExponent => c.receiver.exponent = v,
            Self::ReceiverAcceptance => c.receiver.acceptance_deg = v,
            Self::Separation => c.geometry.separation_mm = v,
            Self::Crossing => c.geometry.crossing_distance_mm = v,
            Self::Recess => c.geometry.recess_mm = v,
            Self::Gain => {}
        }
    }
}

/// What to fit.
#[derive(Debug, Clone, PartialEq)]
pub struct CurveFitSpec {
    /// The starting sensor: free parameters start here, the rest are held at it.
    pub start: SensorConfig,
    /// Reflectance of the card the curve was measured over.
    pub card: f64,
    pub free: Vec<ModelParameter>,
    pub quadrature: CurveQuadrature,
    pub options: FitOptions,
    /// For a relative curve, the collector current (A) assumed at its measured peak:
    /// sets the responsivity (a relative curve has no absolute level; `None` keeps the
    /// start's responsivity).
    pub relative_peak_current_a: Option<f64>,
}

/// One point of a fit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FitPoint {
    pub line: usize,
    pub distance_mm: f64,
    pub measured: f64,
    pub model: f64,
    /// (model − measured) / measured.
    pub relative_error: f64,
}

/// One parameter's outcome, in the settings' terms.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FittedModelParameter {
    pub parameter: ModelParameter,
    pub key: String,
    pub unit: String,
    pub value: f64,
    pub std_error: Option<f64>,
    pub status: coincide_fit::Status,
}

/// The fitted sensor and how well it fits.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CurveFit {
    /// The start with the fitted values (and, for a curve in mA, the responsivity).
    #[serde(skip)]
    pub config: SensorConfig,
    pub card: f64,
    pub unit: CurveUnit,
    pub points: Vec<FitPoint>,
    /// Every free parameter, and the gain.
    pub parameters: Vec<FittedModelParameter>,
    /// Names (`--free` names) the correlations are over.
    pub correlated: Vec<String>,
    pub correlations: Vec<Vec<f64>>,
    /// Free parameters the curve cannot determine (held at their given values).
    pub undetermined: Vec<String>,
    pub converged: bool,
    pub iterations: usize,
    /// RMS of the weighted residuals.
    pub rms_weighted: f64,
}

/// Why a fit was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CurveFitError {
    #[error("the curve has {points} points (lines {first}–{last}), fewer than the {free} free parameters ({names}): free fewer (--free) or measure more points")]
    TooFewPoints {
        points: usize,
        first: usize,
        last: usize,
        free: usize,
        names: String,
    },
    #[error("the fit did not converge in {iterations} iterations (sum of squares {ssr:.3e}, worst point line {line}: d_mm {distance_mm}, measured {measured}, model {model:.4}); start nearer (--sensor-file) or free fewer parameters")]
    NotConverged {
        iterations: usize,
        ssr: f64,
        line: usize,
        distance_mm: f64,
        measured: f64,
        model: f64,
    },
    #[error("{0}")]
    Fit(#[from] coincide_fit::FitError),
    #[error("the starting sensor gives no signal over the card at any of the curve's distances: it cannot be fitted from there")]
    Dark,
    #[error("{0}")]
    Config(String),
}

/// The weight of each point: relative error, floored at a tenth of the peak (the
/// far tail's digitised values are no more exact than a tenth of the peak's).
fn weights(curve: &DistanceCurve) -> Vec<f64> {
    let top = curve.peak().1.max(f64::MIN_POSITIVE);
    curve
        .points
        .iter()
        .map(|p| 1.0 / p.current.max(0.1 * top))
        .collect()
}

fn with_values(start: &SensorConfig, free: &[ModelParameter], x: &[f64]) -> SensorConfig {
    let mut c = start.clone();
    for (p, v) in free.iter().zip(x) {
        p.set(&mut c, *v);
    }
    c
}

/// The model curve (flux in µW) at the curve's distances.
pub fn model_curve_uw(
    config: &SensorConfig,
    distances_mm: &[f64],
    card: f64,
    q: &CurveQuadrature,
) -> Vec<f64> {
    distances_mm
        .iter()
        .map(|&d| 1e6 * uniform_card_flux_w(config, d, card, q))
        .collect()
}

/// Fits the model to `curve`; see the module's documentation.
pub fn fit_curve(curve: &DistanceCurve, spec: &CurveFitSpec) -> Result<CurveFit, CurveFitError> {
    let n = curve.points.len();
    let mut free: Vec<ModelParameter> = Vec::new();
    for p in &spec.free {
        if *p != ModelParameter::Gain && !free.contains(p) {
            free.push(*p);
        }
    }
    // The gain is always fitted: a curve's scale says nothing about the shape.
    let nfree = free.len() + 1;
    if n < nfree {
        let names: Vec<&str> = spec.free.iter().map(|p| p.name()).collect();
        return Err(CurveFitError::TooFewPoints {
            points: n,
            first: curve.points[0].line,
            last: curve.points[n - 1].line,
            free: nfree,
            names: names.join(", "),
        });
    }
    let ds: Vec<f64> = curve.points.iter().map(|p| p.distance_mm).collect();
    let ys: Vec<f64> = curve.points.iter().map(|p| p.current).collect();
    let w = weights(curve);
    // The starting gain: the best scale of the starting shape.
    let m0 = model_curve_uw(&spec.start, &ds, spec.card, &spec.quadrature);
    let (num, den) = m0
        .iter()
        .zip(&ys)
        .zip(&w)
        .fold((0.0, 0.0), |(a, b), ((m, y), w)| {
            (a + w * w * m * y, b + w * w * m * m)
        });
    if !(den > 0.0 && num > 0.0) {
        return Err(CurveFitError::Dark);
    }
    let g0 = num / den;
    let mut params: Vec<Parameter> = free
        .iter()
        .map(|p| {
            let (lo, hi) = p.bounds();
            let v = p.get(&spec.start);
            let scale = match p {
                ModelParameter::EmitterExponent | ModelParameter::ReceiverExponent => v.max(1.0),
                ModelParameter::EmitterCutoff | ModelParameter::ReceiverAcceptance => 10.0,
                _ => v.abs().max(0.5),
            };
            Parameter::free(p.name(), v.clamp(lo, hi), lo, hi, scale)
        })
        .collect();
    params.push(Parameter::free("gain", g0, 0.0, g0 * 1e6, g0).required());
    let nf = free.len();
    let residuals = |x: &[f64]| -> Vec<f64> {
        let c = with_values(&spec.start, &free, &x[..nf]);
        let g = x[nf];
        model_curve_uw(&c, &ds, spec.card, &spec.quadrature)
            .iter()
            .zip(&ys)
            .zip(&w)
            .map(|((m, y), w)| (g * m - y) * w)
            .collect()
    };
    let report: FitReport = coincide_fit::fit(residuals, &params, &spec.options)?;
    let x = report.values();
    let config = with_values(&spec.start, &free, &x[..nf]);
    let gain = x[nf];
    let model = model_curve_uw(&config, &ds, spec.card, &spec.quadrature);
    let points: Vec<FitPoint> = curve
        .points
        .iter()
        .zip(&model)
        .map(|(p, m)| FitPoint {
            line: p.line,
            distance_mm: p.distance_mm,
            measured: p.current,
            model: gain * m,
            relative_error: if p.current > 0.0 {
                (gain * m - p.current) / p.current
            } else {
                f64::INFINITY
            },
        })
        .collect();
    if !report.converged {
        let worst = points
            .iter()
            .zip(&w)
            .max_by(|a, b| {
                ((a.0.model - a.0.measured) * a.1)
                    .abs()
                    .total_cmp(&((b.0.model - b.0.measured) * b.1).abs())
            })
            .map(|(p, _)| *p)
            .unwrap_or(points[0]);
        return Err(CurveFitError::NotConverged {
            iterations: report.iterations,
            ssr: report.sum_of_squares,
            line: worst.line,
            distance_mm: worst.distance_mm,
            measured: worst.measured,
            model: worst.model,
        });
    }
    let mut config = config;
    match (curve.unit, spec.relative_peak_current_a) {
        // gain mA per µW = 1e3 A per W: the collector current per watt on the aperture.
        (CurveUnit::Milliamps, _) => config.electronics.responsivity_a_per_w = gain * 1e3,
        (CurveUnit::Relative, Some(amps)) => {
            // The curve's unit is `amps / peak`; gain is curve units per µW.
            let (_, peak) = curve.peak();
            config.electronics.responsivity_a_per_w = gain * amps / peak * 1e6;
        }
        (CurveUnit::Relative, None) => {}
    }
    config
        .validate()
        .map_err(|e| CurveFitError::Config(e.to_string()))?;
    let all: Vec<ModelParameter> = free.iter().copied().chain([ModelParameter::Gain]).collect();
    let parameters = all
        .iter()
        .zip(&report.parameters)
        .map(|(p, f)| {
            let (key, unit) = p.key();
            FittedModelParameter {
                parameter: *p,
                key: key.to_owned(),
                unit: unit.to_owned(),
                value: f.value,
                std_error: f.std_error,
                status: f.status,
            }
        })
        .collect();
    let name_of = |s: &str| {
        ModelParameter::parse(s)
            .map_or("gain", ModelParameter::name)
            .to_owned()
    };
    Ok(CurveFit {
        config,
        card: spec.card,
        unit: curve.unit,
        points,
        parameters,
        correlated: report.correlated.iter().map(|s| name_of(s)).collect(),
        correlations: report.correlations.clone(),
        undetermined: report.undetermined.iter().map(|s| name_of(s)).collect(),
        converged: report.converged,
        iterations: report.iterations,
        rms_weighted: (report.sum_of_squares / n as f64).sqrt(),
    })
}

impl CurveFit {
    /// The worst |relative error| over the points from `from_mm` out to the last point
    /// at or above `fraction` of the measured peak, and where it is.
    pub fn worst_relative_error(&self, from_mm: f64, fraction: f64) -> Option<FitPoint> {
        let top = self.points.iter().map(|p| p.measured).fold(0.0, f64::max);
        let last = self
            .points
            .iter()
            .rposition(|p| p.measured >= fraction * top)?;
        self.points[..=last]
            .iter()
            .filter(|p| p.distance_mm >= from_mm - 1e-9)
            .copied()
            .max_by(|a, b| a.relative_error.abs().total_cmp(&b.relative_error.abs()))
    }

    /// The header lines of a fitted settings file: what was fitted to what, and how well.
    pub fn header(&self, curve_name: &str, free: &[ModelParameter]) -> String {
        let mut h = String::new();
        let names: Vec<&str> = free.iter().map(|p| p.name()).collect();
        h += &format!(
            "# Fitted by `coincide sensor fit` to {curve_name} (card reflectance {}; free: {}).\n",
            self.card,
            names.join(",")
        );
        for p in &self.parameters {
            let se = p
                .std_error
                .map_or(String::new(), |e| format!(" ± {}", sig(e)));
            h += &format!(
                "#   {} = {}{} {} ({})\n",
                p.key,
                sig(p.value),
                se,
                p.unit,
                status_text(p.status)
            );
        }
        if let Some(w) = self.worst_relative_error(0.0, 0.2) {
            h += &format!(
                "#   worst relative error out to the 20 % point: {:+.1} % at {} mm; weighted RMS {:.4}\n",
                100.0 * w.relative_error,
                w.distance_mm,
                self.rms_weighted
            );
        }
        h
    }
}

fn status_text(s: coincide_fit::Status) -> &'static str {
    match s {
        coincide_fit::Status::Fitted => "fitted",
        coincide_fit::Status::AtBound => "fitted, on its bound",
        coincide_fit::Status::Held => "held",
        coincide_fit::Status::Undetermined => "undetermined by the curve: held at its given value",
    }
}

/// Six significant digits, without trailing noise.
fn sig(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        return format!("{v}");
    }
    let digits = (5 - v.abs().log10().floor() as i32).clamp(0, 12) as usize;
    let s = format!("{v:.digits$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

impl std::fmt::Display for CurveFit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let unit = match self.unit {
            CurveUnit::Relative => "relative",
            CurveUnit::Milliamps => "mA",
        };
        writeln!(
            f,
            "Fit of the optical model to {} points over a card of reflectance {} ({} iterations, {}):",
            self.points.len(),
            self.card,
            self.iterations,
            if self.converged { "converged" } else { "NOT converged" }
        )?;
        writeln!(
            f,
            "\n  line   d (mm)   measured ({unit})   model   residual   relative"
        )?;
        for p in &self.points {
            writeln!(
                f,
                "  {:>4}  {:>7.3}  {:>15.4}  {:>7.4}  {:>+9.4}  {:>+8.1} %",
                p.line,
                p.distance_mm,
                p.measured,
                p.model,
                p.model - p.measured,
                100.0 * p.relative_error
            )?;
        }
        writeln!(
            f,
            "\n  parameter                        value         std error   status"
        )?;
        for p in &self.parameters {
            let name = format!("{} ({})", p.parameter.name(), p.key);
            writeln!(
                f,
                "  {:<42} {:>12} {:>12}   {}{}",
                name,
                sig(p.value),
                p.std_error.map_or("—".to_string(), sig),
                status_text(p.status),
                if p.unit.is_empty() {
                    String::new()
                } else {
                    format!("; {}", p.unit)
                }
            )?;
        }
        if !self.correlated.is_empty() {
            writeln!(f, "\n  correlations")?;
            write!(f, "  {:<20}", "")?;
            for n in &self.correlated {
                write!(f, " {:>10}", truncate(n, 10))?;
            }
            writeln!(f)?;
            for (n, row) in self.correlated.iter().zip(&self.correlations) {
                write!(f, "  {:<20}", n)?;
                for v in row {
                    write!(f, " {:>+10.3}", v)?;
                }
                writeln!(f)?;
            }
        }
        if self.undetermined.is_empty() {
            writeln!(f, "\n  The curve determines every free parameter.")?;
        } else {
            writeln!(
                f,
                "\n  The curve cannot determine: {} (held at their given values).",
                self.undetermined.join(", ")
            )?;
        }
        if let Some(w) = self.worst_relative_error(0.0, 0.2) {
            writeln!(
                f,
                "  Worst relative error out to the 20 % point: {:+.1} % at {} mm (line {}).",
                100.0 * w.relative_error,
                w.distance_mm,
                w.line
            )?;
        }
        Ok(())
    }
}

fn truncate(s: &str, n: usize) -> &str {
    match s.char_indices().nth(n) {
        Some((i, _)) => &s[..i],
        None => s,
    }
}
