//! The trigger height against paper reflectance and tilt.

use std::fmt;
use std::io::Write;

use coincide_plot::{Figure, Series};
use coincide_render::Scene;
use coincide_sensor::{Calibration, Sensor, SensorConfig, SensorPose};
use serde::{Deserialize, Serialize};

use super::{csv, reflectance, sensor};
use crate::sensor::{open_backend, BackendReport};
use crate::spec::Backend;
use crate::Error;

/// The height at which the sensor fires coming down, against the paper's
/// reflectance and against a tilt of the package (over the calibration paper,
/// with the untilted thresholds).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TriggerHeightSpec {
    /// Paper reflectances, each in [0, 1].
    pub reflectances: Vec<f64>,
    /// Tilts (deg), each applied about and, separately, across the baseline.
    pub tilts_deg: Vec<f64>,
    pub sensor: Option<SensorConfig>,
    pub backend: Backend,
}

/// One paper reflectance of a [`TriggerHeightStudy`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ByReflectance {
    pub reflectance: f64,
    /// `None`: it never fires.
    pub trigger_height_mm: Option<f64>,
}

/// One tilt of a [`TriggerHeightStudy`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ByTilt {
    pub tilt_deg: f64,
    /// Tilted about the baseline; `None`: it never fires.
    pub about_baseline_mm: Option<f64>,
    /// Tilted across the baseline.
    pub across_baseline_mm: Option<f64>,
}

/// What [`TriggerHeightSpec::run`] found.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TriggerHeightStudy {
    pub calibration: Calibration,
    pub backend: BackendReport,
    pub vs_reflectance: Vec<ByReflectance>,
    pub vs_tilt: Vec<ByTilt>,
}

impl TriggerHeightSpec {
    /// The command's study: ρ = 0.05 to 0.95 in steps of 0.05, tilts 0 to 20° by 1°.
    pub fn standard(sensor: Option<SensorConfig>, backend: Backend) -> Self {
        Self {
            reflectances: (1..=19).map(|i| f64::from(i) / 20.0).collect(),
            tilts_deg: (0..=20).map(f64::from).collect(),
            sensor,
            backend,
        }
    }

    pub fn validate(&self) -> Result<(), Error> {
        for (i, r) in self.reflectances.iter().enumerate() {
            reflectance(&format!("reflectances[{i}]"), *r)?;
        }
        if let Some(t) = self
            .tilts_deg
            .iter()
            .find(|t| !(t.is_finite() && t.abs() < 90.0))
        {
            return Err(Error::out_of_range(
                "tilts_deg",
                t,
                "a tilt must lie in (-90, 90) degrees",
            ));
        }
        if self.reflectances.len() + 2 * self.tilts_deg.len() > 1000 {
            return Err(Error::out_of_range(
                "reflectances, tilts_deg",
                format!("{} and {}", self.reflectances.len(), self.tilts_deg.len()),
                "at most 1000 searches (reflectances + 2 × tilts)",
            ));
        }
        Ok(())
    }

    pub fn run(
        &self,
        verbose: bool,
        notes: &mut dyn Write,
        progress: &mut dyn FnMut(u64, u64),
    ) -> Result<TriggerHeightStudy, Error> {
        self.validate()?;
        let s = sensor(self.sensor.as_ref())?;
        let paper = s.config().calibration.paper_reflectance;
        // One search per job, each a few batches on the backend.
        let mut jobs: Vec<(Option<usize>, f64)> =
            self.reflectances.iter().map(|r| (None, *r)).collect();
        for axis in 0..2 {
            jobs.extend(self.tilts_deg.iter().map(|t| (Some(axis), *t)));
        }
        let mut b = open_backend(self.backend, verbose, notes)?;
        let width = b.batch_width();
        let mut found: Vec<Option<f64>> = Vec::with_capacity(jobs.len());
        for (i, (axis, x)) in jobs.iter().enumerate() {
            let (tilted, rho) = match axis {
                None => (s.clone(), *x),
                Some(axis) => {
                    let mut c = s.config().clone();
                    c.optics.tilt_deg[*axis] = *x;
                    // The same thresholds: the sensor was calibrated untilted.
                    c.electronics.v_on = Some(s.v_on());
                    c.electronics.v_off = Some(s.v_off());
                    (Sensor::new(c)?, paper)
                }
            };
            let scene = b.prepare(Scene::Uniform(rho))?;
            found.push(
                tilted.trigger_height_over(&SensorPose::at_height(0.0), width, |p| {
                    b.flux(tilted.config(), &scene, p)
                })?,
            );
            progress(i as u64 + 1, jobs.len() as u64);
        }
        let (by_rho, by_tilt) = found.split_at(self.reflectances.len());
        let (about, across) = by_tilt.split_at(self.tilts_deg.len());
        Ok(TriggerHeightStudy {
            calibration: s.config().calibration.clone(),
            backend: BackendReport::of(&b),
            vs_reflectance: (self.reflectances.iter().zip(by_rho))
                .map(|(r, h)| ByReflectance {
                    reflectance: *r,
                    trigger_height_mm: *h,
                })
                .collect(),
            vs_tilt: (self.tilts_deg.iter().zip(about).zip(across))
                .map(|((t, a), c)| ByTilt {
                    tilt_deg: *t,
                    about_baseline_mm: *a,
                    across_baseline_mm: *c,
                })
                .collect(),
        })
    }
}

/// A trigger height to 3 decimals, or `never fires`.
fn fires_at(h: Option<f64>) -> String {
    h.map_or("never fires".to_string(), |v| format!("{v:.3}"))
}

/// The text of `coincide sensor trigger-height`: the heights against paper reflectance, then
/// against tilt.
impl fmt::Display for TriggerHeightStudy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let c = &self.calibration;
        let (paper, calibrated) = (c.paper_reflectance, c.trigger_height_mm);
        write!(f, "trigger height (mm) of the sensor calibrated to fire at {calibrated} mm over ρ = {paper}\n\n  paper ρ        trigger height (mm)\n")?;
        for r in &self.vs_reflectance {
            let h = fires_at(r.trigger_height_mm);
            writeln!(f, "  {:>12.2}   {h}", r.reflectance)?;
        }
        writeln!(
            f,
            "\n  tilt (deg)   about the baseline   across the baseline   (over ρ = {paper})"
        )?;
        for r in &self.vs_tilt {
            let (a, c) = (
                fires_at(r.about_baseline_mm),
                fires_at(r.across_baseline_mm),
            );
            writeln!(f, "  {:>10.1}   {a:>18}   {c:>19}", r.tilt_deg)?;
        }
        Ok(())
    }
}

impl TriggerHeightStudy {
    /// A row per paper reflectance (`reflectance`) and per tilt (`tilt`), with a header; an
    /// empty cell where the sensor never fires.
    pub fn to_csv(&self) -> String {
        let cell = |h: Option<f64>| h.map_or(String::new(), |v| format!("{v}"));
        let mut s = csv(
            "study,x,trigger_height_mm,trigger_height_across_mm\n",
            &self.vs_reflectance,
            |r| {
                format!(
                    "reflectance,{},{},",
                    r.reflectance,
                    cell(r.trigger_height_mm)
                )
            },
        );
        for r in &self.vs_tilt {
            let (a, c) = (cell(r.about_baseline_mm), cell(r.across_baseline_mm));
            s.push_str(&format!("tilt,{},{a},{c}\n", r.tilt_deg));
        }
        s
    }

    /// The trigger height against paper reflectance and against tilt (no point: never fires).
    pub fn figures(&self) -> Vec<Figure> {
        let c = &self.calibration;
        let (paper, calibrated) = (c.paper_reflectance, c.trigger_height_mm);
        let figure = |id, title, x_label, series: Vec<Series>| Figure {
            id,
            title,
            x_label,
            y_label: "trigger height (mm)",
            series,
            reference_lines: vec![("calibrated height".into(), calibrated)],
            caption: String::new(),
        };
        let tilt = |name: &str, h: fn(&ByTilt) -> Option<f64>| Series {
            name: name.into(),
            points: self.vs_tilt.iter().map(|r| (r.tilt_deg, h(r))).collect(),
        };
        vec![
            figure(
                "trigger-height-vs-reflectance",
                "Trigger height vs paper reflectance (no point: never fires)".into(),
                "paper reflectance ρ",
                vec![Series {
                    name: "fires coming down at".into(),
                    points: (self.vs_reflectance.iter())
                        .map(|r| (r.reflectance, r.trigger_height_mm))
                        .collect(),
                }],
            ),
            figure(
                "trigger-height-vs-tilt",
                format!("Trigger height vs sensor tilt, ρ = {paper}"),
                "tilt (deg)",
                vec![
                    tilt("about the baseline", |r| r.about_baseline_mm),
                    tilt("across the baseline", |r| r.across_baseline_mm),
                ],
            ),
        ]
    }
}
