//! Flux and trigger state along a straight path over printed artwork.

use std::fmt;
use std::io::Write;
use std::sync::Arc;

use coincide_artwork::{ArtworkSurface, Inks, Raster};
use coincide_plot::Figure;
use coincide_render::Scene;
use coincide_sensor::{SensorConfig, SensorPose};
use serde::{Deserialize, Serialize};

use super::{
    csv, fluxes, positive_mm, reflectance, sensor, signal_figure, trigger_states, yes, MAX_SAMPLES,
    SCAN_TARGET_DPI,
};
use crate::sensor::{open_backend, BackendReport};
use crate::spec::{ArtworkFile, Backend};
use crate::Error;

/// Where the emitter is along a scan's path.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ScanEmitter {
    /// The emitter ahead of the receiver along the path.
    #[default]
    Ahead,
    /// The emitter behind (the simulation's orientation for a scan inward across line
    /// B, where the emitter points radially outward).
    Behind,
}

/// Flux and trigger state along a straight path over printed artwork, the sensor's
/// baseline along the path (receiver to emitter, the emitter ahead unless
/// [`ScanEmitter::Behind`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScanSpec {
    /// The artwork (`None`: the built-in target rendered at [`SCAN_TARGET_DPI`]).
    pub artwork: Option<ArtworkFile>,
    /// The inks by name (`None`: the defaults).
    pub inks: Option<Inks>,
    /// The ink the artwork is printed with (grey 0 has its reflectance).
    pub ink: String,
    /// The paper it is printed on (grey 255 has its reflectance).
    pub paper: String,
    /// Reflectance of the work surface beyond the artwork, in [0, 1].
    pub surface: f64,
    /// Start and end of the path, world X, Y (mm).
    pub from_mm: [f64; 2],
    pub to_mm: [f64; 2],
    /// Distance between samples along the path (mm).
    pub step_mm: f64,
    /// Face height above the surface (mm).
    pub height_mm: f64,
    /// Where the emitter is along the path.
    #[serde(default)]
    pub emitter: ScanEmitter,
    pub sensor: Option<SensorConfig>,
    pub backend: Backend,
}

/// One sample of a [`ScanStudy`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScanPoint {
    /// Along the path from its start.
    pub distance_mm: f64,
    pub x_mm: f64,
    pub y_mm: f64,
    pub flux_w: f64,
    pub signal_v: f64,
    /// The trigger state travelling along the path.
    pub fired: bool,
}

/// What [`ScanSpec::run`] found.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScanStudy {
    pub height_mm: f64,
    pub ink: String,
    pub ink_reflectance: f64,
    pub paper: String,
    pub paper_reflectance: f64,
    pub emitter: ScanEmitter,
    pub backend: BackendReport,
    pub points: Vec<ScanPoint>,
    /// The calibrated thresholds (V); not in the JSON.
    #[serde(skip)]
    pub v_on: f64,
    #[serde(skip)]
    pub v_off: f64,
}

impl ScanSpec {
    /// The reflectance of the ink named `name` for `option`.
    fn ink(&self, option: &str, name: &str) -> Result<f64, Error> {
        let inks = self.inks.clone().unwrap_or_default();
        inks.get(name)
            .map_err(|e| Error::out_of_range(option, name, e.to_string()))
    }

    /// The sample points (distance along the path and world X, Y, mm) and the
    /// baseline's azimuth (rad).
    fn path(&self) -> (Vec<(f64, [f64; 2])>, f64) {
        let (from, to) = (self.from_mm, self.to_mm);
        let length = (to[0] - from[0]).hypot(to[1] - from[1]);
        let n = (length / self.step_mm).floor() as usize + 1;
        let dir = [
            (to[0] - from[0]) / length.max(1e-12),
            (to[1] - from[1]) / length.max(1e-12),
        ];
        let points = (0..n)
            .map(|i| {
                let d = self.step_mm * i as f64;
                (d, [from[0] + d * dir[0], from[1] + d * dir[1]])
            })
            .collect();
        let along = dir[1].atan2(dir[0]);
        let baseline = match self.emitter {
            ScanEmitter::Ahead => along,
            ScanEmitter::Behind => along + std::f64::consts::PI,
        };
        (points, baseline)
    }

    pub fn validate(&self) -> Result<(), Error> {
        self.ink("--ink", &self.ink)?;
        self.ink("--paper", &self.paper)?;
        reflectance("--surface", self.surface)?;
        for (name, xy) in [("--from", self.from_mm), ("--to", self.to_mm)] {
            if xy.iter().any(|v| !v.is_finite()) {
                return Err(Error::out_of_range(
                    name,
                    format!("{},{}", xy[0], xy[1]),
                    "must be a finite X,Y in mm",
                ));
            }
        }
        positive_mm("--step", self.step_mm, "distance")?;
        positive_mm("--height", self.height_mm, "height")?;
        let length = (self.to_mm[0] - self.from_mm[0]).hypot(self.to_mm[1] - self.from_mm[1]);
        let n = (length / self.step_mm).floor() + 1.0;
        if n > MAX_SAMPLES as f64 {
            return Err(Error::out_of_range(
                "--step",
                self.step_mm,
                format!("{n} samples is more than {MAX_SAMPLES}, the most a study takes"),
            ));
        }
        Ok(())
    }

    pub fn run(
        &self,
        verbose: bool,
        notes: &mut dyn Write,
        progress: &mut dyn FnMut(u64, u64),
    ) -> Result<ScanStudy, Error> {
        self.validate()?;
        let (ink, paper) = (
            self.ink("--ink", &self.ink)?,
            self.ink("--paper", &self.paper)?,
        );
        let raster = match &self.artwork {
            Some(f) => Raster::read_png(&f.png, f.top_left_mm, f.dpi)?,
            None => coincide_artwork::render(
                &coincide_target::TargetDescriptor::teachmover_t(),
                SCAN_TARGET_DPI,
            )?,
        };
        let art = Arc::new(ArtworkSurface::new(raster, ink, paper, self.surface)?);
        let s = sensor(self.sensor.as_ref())?;
        let (path, baseline) = self.path();
        let poses: Vec<SensorPose> = path
            .iter()
            .map(|(_, xy)| SensorPose {
                xy_mm: *xy,
                height_mm: self.height_mm,
                baseline_rad: baseline,
            })
            .collect();
        let mut b = open_backend(self.backend, verbose, notes)?;
        let scene = b.prepare(Scene::Artwork(art))?;
        let flux = fluxes(&mut b, &s, &poses, &scene, progress)?;
        let signals: Vec<f64> = flux.iter().map(|f| s.signal_v(*f)).collect();
        let fired = trigger_states(&s, &signals, false, false);
        let points = (path.iter().zip(&flux))
            .zip(signals.iter().zip(&fired))
            .map(|(((d, xy), f), (v, fired))| ScanPoint {
                distance_mm: *d,
                x_mm: xy[0],
                y_mm: xy[1],
                flux_w: *f,
                signal_v: *v,
                fired: *fired,
            })
            .collect();
        Ok(ScanStudy {
            height_mm: self.height_mm,
            ink: self.ink.clone(),
            ink_reflectance: ink,
            emitter: self.emitter,
            paper: self.paper.clone(),
            paper_reflectance: paper,
            backend: BackendReport::of(&b),
            points,
            v_on: s.v_on(),
            v_off: s.v_off(),
        })
    }
}

/// The text of `coincide sensor scan`: a row per sample along the path.
impl fmt::Display for ScanStudy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "sensor scan over artwork at {} mm ({} ρ = {}, {} ρ = {}); baseline along the path, the emitter {} the receiver\n\n  distance (mm)        x (mm)        y (mm)     flux (nW)  fired\n", self.height_mm, self.ink, self.ink_reflectance, self.paper, self.paper_reflectance, match self.emitter { ScanEmitter::Ahead => "ahead of", ScanEmitter::Behind => "behind" })?;
        for p in &self.points {
            let (d, x, y) = (p.distance_mm, p.x_mm, p.y_mm);
            let fired = yes(p.fired);
            writeln!(
                f,
                "  {d:>13.3} {x:>13.3} {y:>13.3} {:>13.2}  {fired}",
                p.flux_w * 1e9
            )?;
        }
        Ok(())
    }
}

impl ScanStudy {
    /// A row per sample, with a header.
    pub fn to_csv(&self) -> String {
        csv(
            "distance_mm,x_mm,y_mm,flux_w,signal_v,fired\n",
            &self.points,
            |p| {
                let (d, x, y, f) = (p.distance_mm, p.x_mm, p.y_mm, p.flux_w);
                format!("{d},{x},{y},{f},{},{}", p.signal_v, p.fired)
            },
        )
    }

    /// The signal along the path (`sensor-scan`).
    pub fn figures(&self) -> Vec<Figure> {
        vec![signal_figure(
            "sensor-scan",
            format!("Scan over artwork at {} mm", self.height_mm),
            "distance along the path (mm)",
            self.points.iter().map(|p| (p.distance_mm, p.signal_v)),
            (self.v_on, self.v_off),
        )]
    }
}
