//! Studies of the physical sensor on its own (`coincide sensor`): the flux, signal and
//! trigger state against height over a uniform surface ([`CurveSpec`]), across a
//! straight dark/light edge ([`EdgeSpec`]), along a path over printed artwork
//! ([`ScanSpec`]), and the trigger height against background and tilt
//! ([`TriggerHeightSpec`]).
//!
//! Each specification is checked by its `validate` (bad input: an [`Error`] whose
//! [`Error::is_bad_input`] holds) and computed by its `run` on the flux backend it
//! names, giving a typed study whose serialization is the command's `--format json`.
//! `notes` takes the backend's notes; `progress(done, of)` is called as the flux is
//! computed.
//!
//! Each study's `Display` is the command's text, its `to_csv` the command's CSV, and
//! its `figures` the plots `--out` draws.

use std::fmt;
use std::io::Write;
use std::sync::Arc;

use coincide_artwork::{check_reflectance, ArtworkSurface, Inks, Raster};
use coincide_plot::{Figure, Series};
use coincide_render::{FluxBackend, PreparedScene, Scene};
use coincide_sensor::{Calibration, EdgeSurface, Sensor, SensorConfig, SensorPose};
use serde::{Deserialize, Serialize};

use crate::sensor::{open_backend, BackendReport};
use crate::spec::{ArtworkFile, Backend};
use crate::Error;

/// The most flux evaluations one study's grid may ask for.
pub const MAX_SAMPLES: usize = 100_000;

/// Resolution the built-in target is rendered at for a scan without an artwork file (dpi).
pub const SCAN_TARGET_DPI: f64 = 300.0;

/// The sensor of `config` (`None`: the reference sensor), checked and calibrated.
pub fn sensor(config: Option<&SensorConfig>) -> Result<Sensor, Error> {
    Ok(Sensor::new(config.cloned().unwrap_or_default())?)
}

/// Checks a reflectance in [0, 1].
fn reflectance(name: &str, v: f64) -> Result<(), Error> {
    Ok(check_reflectance(name, v)?)
}

/// Checks a grid of 1 to [`MAX_SAMPLES`] finite values, each `> 0` with `positive`.
fn grid(name: &str, values: &[f64], positive: bool) -> Result<(), Error> {
    if values.is_empty() || values.len() > MAX_SAMPLES {
        return Err(Error::out_of_range(
            name,
            format!("{} values", values.len()),
            format!("a study takes 1 to {MAX_SAMPLES} values"),
        ));
    }
    match values
        .iter()
        .find(|v| !(v.is_finite() && (!positive || **v > 0.0)))
    {
        Some(v) if positive => Err(Error::out_of_range(
            name,
            v,
            "heights must be finite and > 0 mm",
        )),
        Some(v) => Err(Error::out_of_range(name, v, "must be a finite number")),
        None => Ok(()),
    }
}

/// Checks a finite length > 0 mm (`what`: a height, a distance).
fn positive_mm(name: &str, v: f64, what: &str) -> Result<(), Error> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(Error::out_of_range(
            name,
            v,
            format!("must be a finite {what} > 0 mm"),
        ))
    }
}

/// The flux at every pose, in blocks so that `progress` can follow it.
fn fluxes(
    b: &mut FluxBackend,
    s: &Sensor,
    poses: &[SensorPose],
    scene: &PreparedScene,
    progress: &mut dyn FnMut(u64, u64),
) -> Result<Vec<f64>, Error> {
    let block = if b.name() == "gpu" { 4096 } else { 32 };
    let mut out = Vec::with_capacity(poses.len());
    for chunk in poses.chunks(block) {
        out.extend(b.flux(s.config(), scene, chunk)?);
        progress(out.len() as u64, poses.len() as u64);
    }
    Ok(out)
}

/// The trigger state at each signal, fed in order from the first (`reverse`: the last).
fn trigger_states(s: &Sensor, signals: &[f64], fired: bool, reverse: bool) -> Vec<bool> {
    let mut t = s.trigger();
    t.fired = fired;
    let mut states = vec![false; signals.len()];
    let order: Box<dyn Iterator<Item = usize>> = if reverse {
        Box::new((0..signals.len()).rev())
    } else {
        Box::new(0..signals.len())
    };
    for i in order {
        states[i] = t.update(signals[i]);
    }
    states
}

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
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CurvePoint {
    pub height_mm: f64,
    pub flux_w: f64,
    /// The noiseless signal (V).
    pub signal_v: f64,
    /// The trigger state coming down from above (as in step 1).
    pub fired: bool,
}

/// What [`CurveSpec::run`] found.
#[derive(Debug, Clone, PartialEq, Serialize)]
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

/// Which side of the edge the emitter is on, as the package sits across it (the
/// baseline perpendicular to the edge, turned by the edge angle).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EdgeEmitter {
    /// The emitter towards the light side: it leads travelling dark to light and
    /// trails light to dark (the simulation's step 2 onto line B: the emitter
    /// radially outward, over the paper, as the hand moves in).
    #[default]
    Light,
    /// The emitter towards the dark side (the package turned half round).
    Dark,
}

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

/// Flux and trigger state as the package crosses a straight dark/light edge through
/// the origin. The convention of every sensor study: the package's baseline runs from
/// the receiver to the emitter (the package frame's +x); here positions are the
/// package centre's along x, the dark side negative, so with the default
/// [`EdgeEmitter::Light`] the emitter is on the +x (light) side.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EdgeSpec {
    /// Face height above the surface (mm).
    pub height_mm: f64,
    /// Reflectances of the two sides, in [0, 1].
    pub dark: f64,
    pub light: f64,
    /// Package-centre positions along the baseline (mm, dark side negative).
    pub positions_mm: Vec<f64>,
    /// Angle of the edge from perpendicular to the baseline (deg), in (-90, 90).
    pub edge_angle_deg: f64,
    /// Which side the emitter is on.
    #[serde(default)]
    pub emitter: EdgeEmitter,
    pub sensor: Option<SensorConfig>,
    pub backend: Backend,
}

/// One position of an [`EdgeStudy`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EdgePoint {
    pub position_mm: f64,
    pub flux_w: f64,
    /// The noiseless signal (V); in the CSV, not in the JSON.
    #[serde(skip)]
    pub signal_v: f64,
    /// The trigger state travelling dark to light.
    pub fired: bool,
    /// The trigger state travelling back, light to dark.
    pub fired_light_to_dark: bool,
}

/// Where the trigger switches (mm along the baseline), `None` where it never does.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SwitchPoints {
    /// Travelling dark to light, the signal reaches V_on.
    pub dark_to_light: Option<f64>,
    /// Travelling light to dark, the signal falls below V_off.
    pub light_to_dark: Option<f64>,
}

/// What [`EdgeSpec::run`] found.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EdgeStudy {
    pub height_mm: f64,
    pub dark: f64,
    pub light: f64,
    pub edge_angle_deg: f64,
    pub emitter: EdgeEmitter,
    pub v_on: f64,
    pub v_off: f64,
    pub points: Vec<EdgePoint>,
    /// Switch positions, refined by bisection between the grid positions bracketing them.
    pub switch_mm: SwitchPoints,
    pub sensor: SensorConfig,
    pub backend: BackendReport,
}

impl EdgeSpec {
    pub fn validate(&self) -> Result<(), Error> {
        reflectance("--dark", self.dark)?;
        reflectance("--light", self.light)?;
        positive_mm("--height", self.height_mm, "height")?;
        if !(self.edge_angle_deg.is_finite() && self.edge_angle_deg.abs() < 90.0) {
            return Err(Error::out_of_range(
                "--edge-angle",
                self.edge_angle_deg,
                "must lie in (-90, 90) degrees",
            ));
        }
        grid("--positions", &self.positions_mm, false)
    }

    fn pose(&self, p: f64) -> SensorPose {
        SensorPose {
            xy_mm: [p, 0.0],
            height_mm: self.height_mm,
            baseline_rad: match self.emitter {
                EdgeEmitter::Light => 0.0,
                EdgeEmitter::Dark => std::f64::consts::PI,
            },
        }
    }

    pub fn run(
        &self,
        verbose: bool,
        notes: &mut dyn Write,
        progress: &mut dyn FnMut(u64, u64),
    ) -> Result<EdgeStudy, Error> {
        self.validate()?;
        let s = sensor(self.sensor.as_ref())?;
        let surface = EdgeSurface {
            point: [0.0, 0.0],
            normal_deg: self.edge_angle_deg,
            dark: self.dark,
            light: self.light,
        };
        let mut b = open_backend(self.backend, verbose, notes)?;
        let scene = b.prepare(Scene::Edge(surface))?;
        let positions = &self.positions_mm;
        let poses: Vec<SensorPose> = positions.iter().map(|p| self.pose(*p)).collect();
        let flux = fluxes(&mut b, &s, &poses, &scene, progress)?;
        let signals: Vec<f64> = flux.iter().map(|f| s.signal_v(*f)).collect();
        let rising = trigger_states(&s, &signals, false, false);
        let last = rising.last().copied().unwrap_or(false);
        let falling = trigger_states(&s, &signals, last, true);
        // The switch point between grid positions i - 1 and i, by bisection.
        let mut refine = |i: usize, threshold: f64| -> Result<f64, Error> {
            let (mut lo, mut hi) = (positions[i - 1], positions[i]);
            let mut above = |p: f64| -> Result<bool, Error> {
                let f = b.flux(s.config(), &scene, &[self.pose(p)])?;
                Ok(f.first().is_some_and(|f| s.signal_v(*f) >= threshold))
            };
            let lo_above = above(lo)?;
            for _ in 0..30 {
                let mid = 0.5 * (lo + hi);
                if above(mid)? == lo_above {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            Ok(0.5 * (lo + hi))
        };
        let on = (1..positions.len())
            .find(|&i| rising[i] && !rising[i - 1])
            .map(|i| refine(i, s.v_on()))
            .transpose()?;
        let off = (1..positions.len())
            .rev()
            .find(|&i| falling[i] && !falling[i - 1])
            .map(|i| refine(i, s.v_off()))
            .transpose()?;
        let points = (positions.iter().zip(&flux).zip(&signals))
            .zip(rising.iter().zip(&falling))
            .map(|(((p, f), v), (r, d))| EdgePoint {
                position_mm: *p,
                flux_w: *f,
                signal_v: *v,
                fired: *r,
                fired_light_to_dark: *d,
            })
            .collect();
        Ok(EdgeStudy {
            height_mm: self.height_mm,
            dark: self.dark,
            light: self.light,
            edge_angle_deg: self.edge_angle_deg,
            emitter: self.emitter,
            v_on: s.v_on(),
            v_off: s.v_off(),
            points,
            switch_mm: SwitchPoints {
                dark_to_light: on,
                light_to_dark: off,
            },
            sensor: s.config().clone(),
            backend: BackendReport::of(&b),
        })
    }
}

/// The height at which the sensor fires coming down, against the background's
/// reflectance and against a tilt of the package (over the calibration background,
/// with the untilted thresholds).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TriggerHeightSpec {
    /// Background reflectances, each in [0, 1].
    pub reflectances: Vec<f64>,
    /// Tilts (deg), each applied about and, separately, across the baseline.
    pub tilts_deg: Vec<f64>,
    pub sensor: Option<SensorConfig>,
    pub backend: Backend,
}

/// One background of a [`TriggerHeightStudy`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ByReflectance {
    pub reflectance: f64,
    /// `None`: it never fires.
    pub trigger_height_mm: Option<f64>,
}

/// One tilt of a [`TriggerHeightStudy`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ByTilt {
    pub tilt_deg: f64,
    /// Tilted about the baseline; `None`: it never fires.
    pub about_baseline_mm: Option<f64>,
    /// Tilted across the baseline.
    pub across_baseline_mm: Option<f64>,
}

/// What [`TriggerHeightSpec::run`] found.
#[derive(Debug, Clone, PartialEq, Serialize)]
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
        let background = s.config().calibration.background_reflectance;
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
                    (Sensor::new(c)?, background)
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
#[derive(Debug, Clone, PartialEq, Serialize)]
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
#[derive(Debug, Clone, PartialEq, Serialize)]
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

// The studies' renderings (`coincide sensor`'s text, CSV and plots).

/// `yes` or `no`.
fn yes(b: bool) -> &'static str {
    ["no", "yes"][usize::from(b)]
}

/// Rows as CSV: `header`, then one line per item.
fn csv<T>(header: &str, items: &[T], row: impl Fn(&T) -> String) -> String {
    let mut s = String::from(header);
    for i in items {
        s.push_str(&row(i));
        s.push('\n');
    }
    s
}

/// A signal-vs-something plot with the trigger thresholds drawn in.
fn signal_figure(
    id: &'static str,
    title: String,
    x_label: &'static str,
    points: impl Iterator<Item = (f64, f64)>,
    (v_on, v_off): (f64, f64),
) -> Figure {
    Figure {
        id,
        title,
        x_label,
        y_label: "signal (V)",
        series: vec![Series {
            name: "signal".into(),
            points: points.map(|(x, v)| (x, Some(v))).collect(),
        }],
        reference_lines: vec![
            (format!("V_on = {v_on:.3} V"), v_on),
            (format!("V_off = {v_off:.3} V"), v_off),
        ],
        caption: String::new(),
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

/// The text of `coincide sensor edge`: a row per position and the switch positions.
impl fmt::Display for EdgeStudy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "sensor edge at height {} mm, dark ρ = {}, light ρ = {}, edge {}° from perpendicular to the baseline, emitter on the {} side\n\
             positions of the package centre along the baseline (receiver to emitter), dark side negative; fired: travelling dark to light; noiseless signal\n\n  position (mm)     flux (nW)  fired  fired (light to dark)\n",
            self.height_mm,
            self.dark,
            self.light,
            self.edge_angle_deg,
            match self.emitter {
                EdgeEmitter::Light => "light",
                EdgeEmitter::Dark => "dark",
            }
        )?;
        for p in &self.points {
            let (r, d) = (yes(p.fired), yes(p.fired_light_to_dark));
            writeln!(
                f,
                "  {:>13.3} {:>13.2}  {r:<5}  {d}",
                p.position_mm,
                p.flux_w * 1e9
            )?;
        }
        let (on, off) = (self.switch_mm.dark_to_light, self.switch_mm.light_to_dark);
        let at = |v: Option<f64>| v.map_or("never".to_string(), |p| format!("{p:+.4} mm"));
        writeln!(
            f,
            "\nswitch positions: dark to light turns on at {}; light to dark turns off at {}",
            at(on),
            at(off)
        )?;
        match (on, off) {
            (Some(on), Some(off)) => writeln!(f, "hysteresis in position: {:.4} mm", on - off),
            _ => Ok(()),
        }
    }
}

impl EdgeStudy {
    /// A row per position, with a header.
    pub fn to_csv(&self) -> String {
        let header = "position_mm,flux_w,signal_v,fired,fired_light_to_dark\n";
        csv(header, &self.points, |p| {
            let (r, d) = (p.fired, p.fired_light_to_dark);
            format!("{},{},{},{r},{d}", p.position_mm, p.flux_w, p.signal_v)
        })
    }

    /// The signal against position (`sensor-edge`).
    pub fn figures(&self) -> Vec<Figure> {
        vec![signal_figure(
            "sensor-edge",
            format!(
                "Edge response at {} mm, ρ {} / {}",
                self.height_mm, self.dark, self.light
            ),
            "position along the baseline (mm, dark side negative)",
            self.points.iter().map(|p| (p.position_mm, p.signal_v)),
            (self.v_on, self.v_off),
        )]
    }
}

/// A trigger height to 3 decimals, or `never fires`.
fn fires_at(h: Option<f64>) -> String {
    h.map_or("never fires".to_string(), |v| format!("{v:.3}"))
}

/// The text of `coincide sensor trigger-height`: the heights against background, then
/// against tilt.
impl fmt::Display for TriggerHeightStudy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let c = &self.calibration;
        let (background, calibrated) = (c.background_reflectance, c.trigger_height_mm);
        write!(f, "trigger height (mm) of the sensor calibrated to fire at {calibrated} mm over ρ = {background}\n\n  background ρ   trigger height (mm)\n")?;
        for r in &self.vs_reflectance {
            let h = fires_at(r.trigger_height_mm);
            writeln!(f, "  {:>12.2}   {h}", r.reflectance)?;
        }
        writeln!(
            f,
            "\n  tilt (deg)   about the baseline   across the baseline   (over ρ = {background})"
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
    /// A row per background (`reflectance`) and per tilt (`tilt`), with a header; an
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

    /// The trigger height against background and against tilt (no point: never fires).
    pub fn figures(&self) -> Vec<Figure> {
        let c = &self.calibration;
        let (background, calibrated) = (c.background_reflectance, c.trigger_height_mm);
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
                "Trigger height vs background reflectance (no point: never fires)".into(),
                "background reflectance ρ",
                vec![Series {
                    name: "fires coming down at".into(),
                    points: (self.vs_reflectance.iter())
                        .map(|r| (r.reflectance, r.trigger_height_mm))
                        .collect(),
                }],
            ),
            figure(
                "trigger-height-vs-tilt",
                format!("Trigger height vs sensor tilt, ρ = {background}"),
                "tilt (deg)",
                vec![
                    tilt("about the baseline", |r| r.about_baseline_mm),
                    tilt("across the baseline", |r| r.across_baseline_mm),
                ],
            ),
        ]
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

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]

    use super::*;
    use coincide_sensor::Uniform;

    fn quiet<T>(run: impl FnOnce(&mut dyn Write, &mut dyn FnMut(u64, u64)) -> T) -> T {
        let mut calls = 0;
        let t = run(&mut std::io::sink(), &mut |_, _| calls += 1);
        assert!(calls > 0, "progress is reported");
        t
    }

    /// The CPU backend's curve is `coincide_sensor`'s direct evaluation, and its window
    /// is the sensor's own: flux to 1e-9 relative, window ends to 1e-6 mm; the trigger
    /// state coming down agrees with the window and the thresholds.
    #[test]
    fn curve_on_the_cpu_is_the_direct_evaluation() {
        let spec = CurveSpec {
            reflectance: 0.85,
            heights_mm: (0..12).map(|i| 1.5 + f64::from(i)).collect(),
            sensor: None,
            backend: Backend::Reference,
        };
        let c = quiet(|n, p| spec.run(false, n, p)).unwrap();
        let s = Sensor::new(SensorConfig::default()).unwrap();
        assert_eq!((c.v_on, c.v_off), (s.v_on(), s.v_off()));
        assert_eq!(c.points.len(), 12);
        for p in &c.points {
            let direct = s.flux_w(&SensorPose::at_height(p.height_mm), &Uniform(0.85));
            assert!(
                (p.flux_w - direct).abs() <= 1e-9 * direct.abs(),
                "{}: {} vs {direct}",
                p.height_mm,
                p.flux_w
            );
            assert_eq!(p.signal_v, s.signal_v(p.flux_w));
        }
        let [near, far] = c.window_mm.unwrap();
        let (n0, f0) = s.window_mm(0.85).unwrap();
        assert!((near - n0).abs() < 1e-6 && (far - f0).abs() < 1e-6);
        assert!(
            (far - 8.0).abs() < 1e-6,
            "calibrated to fire at 8 mm: {far}"
        );
        for p in &c.points {
            let h = p.height_mm;
            if h > far || p.signal_v < c.v_off {
                assert!(!p.fired, "{h} mm");
            } else if h >= near {
                assert!(p.fired, "{h} mm");
            }
        }
        assert!(c.points.iter().any(|p| p.fired) && c.points.iter().any(|p| !p.fired));
        assert_eq!(c.to_csv().lines().count(), 13);
        assert_eq!(c.to_string().lines().count(), 12 + 5);
        assert!(c.to_string().ends_with(" mm this surface reads dark)\n"));
        assert_eq!(c.figures()[0].series[0].points.len(), 12);
    }

    /// Each switch point lies within 1e-6 mm of where the direct evaluation's signal
    /// crosses its threshold.
    #[test]
    fn edge_switch_points_are_the_threshold_crossings() {
        let spec = EdgeSpec {
            height_mm: 7.0,
            dark: 0.05,
            light: 0.85,
            positions_mm: (0..=16).map(|i| -4.0 + 0.5 * f64::from(i)).collect(),
            edge_angle_deg: 0.0,
            emitter: EdgeEmitter::Light,
            sensor: None,
            backend: Backend::Reference,
        };
        let e = quiet(|n, p| spec.run(false, n, p)).unwrap();
        let s = Sensor::new(SensorConfig::default()).unwrap();
        let surface = EdgeSurface {
            point: [0.0, 0.0],
            normal_deg: 0.0,
            dark: 0.05,
            light: 0.85,
        };
        let signal = |x: f64| s.signal_v(s.flux_w(&spec.pose(x), &surface));
        let on = e.switch_mm.dark_to_light.unwrap();
        let off = e.switch_mm.light_to_dark.unwrap();
        assert!(off < on, "hysteresis: off {off}, on {on}");
        assert!(signal(on - 1e-6) < e.v_on && signal(on + 1e-6) >= e.v_on);
        assert!(signal(off - 1e-6) < e.v_off && signal(off + 1e-6) >= e.v_off);
        assert!(!e.points[0].fired && e.points[16].fired && !e.points[0].fired_light_to_dark);
    }

    /// The package turned half round (`--emitter dark`) over an edge is the default
    /// package over the mirrored edge: the flux at position x with the emitter on the
    /// dark side equals the flux at −x with the emitter on the light side and the two
    /// sides' reflectances swapped (the package is symmetric across its baseline).
    #[test]
    fn the_emitter_side_turns_the_package_half_round() {
        let spec = |emitter, dark, light| EdgeSpec {
            height_mm: 7.0,
            dark,
            light,
            positions_mm: (0..=8).map(|i| -4.0 + f64::from(i)).collect(),
            edge_angle_deg: 0.0,
            emitter,
            sensor: None,
            backend: Backend::Reference,
        };
        let turned = quiet(|n, p| spec(EdgeEmitter::Dark, 0.05, 0.85).run(false, n, p)).unwrap();
        let mirrored = quiet(|n, p| spec(EdgeEmitter::Light, 0.85, 0.05).run(false, n, p)).unwrap();
        let peak = turned.points.iter().map(|p| p.flux_w).fold(0.0, f64::max);
        for (a, b) in turned.points.iter().zip(mirrored.points.iter().rev()) {
            assert_eq!(a.position_mm, -b.position_mm);
            assert!(
                (a.flux_w - b.flux_w).abs() <= 1e-6 * peak,
                "at {} mm: {} vs {}",
                a.position_mm,
                a.flux_w,
                b.flux_w
            );
        }
        // And it is not the default orientation: the emitter's side matters.
        let default = quiet(|n, p| spec(EdgeEmitter::Light, 0.05, 0.85).run(false, n, p)).unwrap();
        let differs = turned
            .points
            .iter()
            .zip(&default.points)
            .any(|(a, b)| (a.flux_w - b.flux_w).abs() > 1e-3 * peak);
        assert!(
            differs,
            "the emitter side should change the flux near the edge"
        );
    }

    #[test]
    fn out_of_range_input_is_bad_input_naming_the_option() {
        let curve = |reflectance, heights_mm: Vec<f64>| CurveSpec {
            reflectance,
            heights_mm,
            sensor: None,
            backend: Backend::Reference,
        };
        let scan = ScanSpec {
            artwork: None,
            inks: None,
            ink: "sepia".into(),
            paper: "paper".into(),
            surface: 0.5,
            from_mm: [0.0, 0.0],
            to_mm: [10.0, 0.0],
            step_mm: 1.0,
            height_mm: 7.0,
            emitter: ScanEmitter::Ahead,
            sensor: None,
            backend: Backend::Reference,
        };
        let fine_scan = ScanSpec {
            ink: "carbon-black".into(),
            ..scan.clone()
        };
        let tiny_step = ScanSpec {
            step_mm: 1e-6,
            ..fine_scan.clone()
        };
        for (e, needle) in [
            (curve(1.5, vec![5.0]).validate(), "--reflectance = 1.5"),
            (curve(0.85, vec![0.0, 1.0]).validate(), "--heights = 0"),
            (curve(0.85, vec![]).validate(), "--heights = 0 values"),
            (scan.validate(), "--ink = sepia: unknown ink 'sepia'"),
            (tiny_step.validate(), "--step = 0.000001"),
        ] {
            let e = e.unwrap_err();
            assert!(e.is_bad_input() && e.to_string().contains(needle), "{e}");
        }
        assert!(fine_scan.validate().is_ok());
    }
}
