//! Flux, signal and trigger state against height over a uniform surface.

use std::fmt;
use std::io::Write;

use coincide_plot::Figure;
use coincide_render::Scene;
use coincide_sensor::{SensorConfig, SensorPose};
use serde::{Deserialize, Serialize};

use super::{csv, fluxes, grid, reflectance, sensor, signal_figure, trigger_states, yes};
use crate::sensor::{open_backend, BackendReport};
use crate::spec::Backend;
use crate::Error;

/// Flux, signal and trigger state vs face height over a uniform surface.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CurveSpec {
    /// Diffuse infrared reflectance of the surface, in [0, 1].
    pub reflectance: f64,
    /// Face heights (mm), each > 0.
    pub heights_mm: Vec<f64>,
    /// The sensor's settings (`None`: the reference sensor).
    pub sensor: Option<SensorConfig>,
    pub backend: Backend,
}

/// One height of a [`CurveStudy`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CurvePoint {
    pub height_mm: f64,
    pub flux_w: f64,
    /// The noiseless signal (V).
    pub signal_v: f64,
    /// The trigger state coming down from above (as in step 1).
    pub fired: bool,
}

/// What [`CurveSpec::run`] found.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CurveStudy {
    pub reflectance: f64,
    /// The calibrated thresholds (V).
    pub v_on: f64,
    pub v_off: f64,
    pub points: Vec<CurvePoint>,
    /// The detection window (mm, near and far), `None` where the surface never fires.
    pub window_mm: Option<[f64; 2]>,
    pub sensor: SensorConfig,
    pub backend: BackendReport,
}

impl CurveSpec {
    pub fn validate(&self) -> Result<(), Error> {
        reflectance("--reflectance", self.reflectance)?;
        grid("--heights", &self.heights_mm, true)
    }

    pub fn run(
        &self,
        verbose: bool,
        notes: &mut dyn Write,
        progress: &mut dyn FnMut(u64, u64),
    ) -> Result<CurveStudy, Error> {
        self.validate()?;
        let s = sensor(self.sensor.as_ref())?;
        let mut b = open_backend(self.backend, verbose, notes)?;
        let scene = b.prepare(Scene::Uniform(self.reflectance))?;
        let poses: Vec<SensorPose> = self
            .heights_mm
            .iter()
            .map(|h| SensorPose::at_height(*h))
            .collect();
        let flux = fluxes(&mut b, &s, &poses, &scene, progress)?;
        let signals: Vec<f64> = flux.iter().map(|f| s.signal_v(*f)).collect();
        let fired = trigger_states(&s, &signals, false, true);
        let width = b.batch_width();
        let window = s.window_over(&SensorPose::at_height(0.0), width, |p| {
            b.flux(s.config(), &scene, p)
        })?;
        let points = (self.heights_mm.iter().zip(&flux))
            .zip(signals.iter().zip(&fired))
            .map(|((h, f), (v, fired))| CurvePoint {
                height_mm: *h,
                flux_w: *f,
                signal_v: *v,
                fired: *fired,
            })
            .collect();
        Ok(CurveStudy {
            reflectance: self.reflectance,
            v_on: s.v_on(),
            v_off: s.v_off(),
            points,
            window_mm: window.map(|(n, f)| [n, f]),
            sensor: s.config().clone(),
            backend: BackendReport::of(&b),
        })
    }
}

/// The text of `coincide sensor curve`: a row per height and the detection window.
impl fmt::Display for CurveStudy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "sensor curve over a uniform surface, ρ = {}; V_on = {:.4} V, V_off = {:.4} V (fired: coming down from above; noiseless signal; {} backend)\n\n  height (mm)     flux (nW)   signal (V)  fired\n", self.reflectance, self.v_on, self.v_off, self.backend.name)?;
        for p in &self.points {
            let (h, v) = (p.height_mm, p.signal_v);
            writeln!(
                f,
                "  {h:>11.3} {:>13.2} {v:>12.5}  {}",
                p.flux_w * 1e9,
                yes(p.fired)
            )?;
        }
        match self.window_mm {
            Some([n, far]) => writeln!(f, "\ndetection window: {n:.3} mm to {far:.3} mm (the sensor fires at {far:.3} mm coming down; below {n:.3} mm this surface reads dark)"),
            None => writeln!(f, "\ndetection window: none (this surface never fires the sensor)"),
        }
    }
}

impl CurveStudy {
    /// A row per height, with a header.
    pub fn to_csv(&self) -> String {
        csv("height_mm,flux_w,signal_v,fired\n", &self.points, |p| {
            format!("{},{},{},{}", p.height_mm, p.flux_w, p.signal_v, p.fired)
        })
    }

    /// The signal against height (`sensor-curve`).
    pub fn figures(&self) -> Vec<Figure> {
        vec![signal_figure(
            "sensor-curve",
            format!("Sensor signal vs height, uniform ρ = {}", self.reflectance),
            "sensor face height (mm)",
            self.points.iter().map(|p| (p.height_mm, p.signal_v)),
            (self.v_on, self.v_off),
        )]
    }
}
