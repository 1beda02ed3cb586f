//! Flux and trigger state across a straight dark/light edge.

use std::fmt;
use std::io::Write;

use coincide_plot::Figure;
use coincide_render::Scene;
use coincide_sensor::{EdgeSurface, SensorConfig, SensorPose};
use serde::{Deserialize, Serialize};

use super::{
    csv, fluxes, grid, positive_mm, reflectance, sensor, signal_figure, trigger_states, yes,
};
use crate::sensor::{open_backend, BackendReport};
use crate::spec::Backend;
use crate::Error;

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
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SwitchPoints {
    /// Travelling dark to light, the signal reaches V_on.
    pub dark_to_light: Option<f64>,
    /// Travelling light to dark, the signal falls below V_off.
    pub light_to_dark: Option<f64>,
}

/// What [`EdgeSpec::run`] found.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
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

    pub(super) fn pose(&self, p: f64) -> SensorPose {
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
